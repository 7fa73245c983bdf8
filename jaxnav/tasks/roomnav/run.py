"""`python -m jaxnav.train --task roomnav`: BRM (Wu et al. 2019) in the MJX houses — the target-room sub-policy trained
by the project's actor-critic, the prior learnt from training houses, ψ_y searched on validation houses, the LSTM
controller trained over the same sub-policy, and random / pure sub-policy / BRM / LSTM controller scored on
unseen houses for every horizon H and exploration steps N; and loading a run for jaxnav.eval."""

import dataclasses
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import checkpoint
from jaxnav.algos.on_policy import CURVES
from jaxnav.plots import curves_plot
from jaxnav.spec import SceneSpec
from jaxnav.tasks.roomnav import brm, guided, plots, roadmap
from jaxnav.tasks.roomnav import controller as ctrl
from jaxnav.tasks.roomnav import episodes as room_episodes
from jaxnav.tasks.roomnav import evaluate as room_eval
from jaxnav.tasks.roomnav import prior as room_prior
from jaxnav.tasks.roomnav import trainer as room_trainer
from jaxnav.tasks.roomnav.checks import validate
from jaxnav.tasks.roomnav.config import RoomNavConfig
from jaxnav.workflow import Job, Study, read_run, report_rate, resumable

RUNS = ("subpolicy", "controller")


def nets(cfg: RoomNavConfig, env):
  return (
    room_trainer.subpolicy_net(cfg, env),
    guided.controller_net(env.spec.num_rooms, cfg.controller.controller_hidden),
  )


def train_subpolicy(cfg: RoomNavConfig, job: Job, key):
  """The target-room-conditioned sub-policy μ(θ_target), every seed in one resumable program: (params (S, ...),
  curves, timing, training tasks)."""
  env = room_trainer.make_env(cfg, job.spec, cfg.train_horizon)
  trainer = room_trainer.make_trainer(cfg, env)
  tasks = jax.jit(lambda: room_trainer.training_tasks(trainer, cfg))()
  metres = np.asarray(tasks.pool.state.optimal)
  print(
    f"training tasks: {cfg.pool} houses; spawn to target room {np.median(metres):.1f} m median, "
    f"{np.percentile(metres, 95):.1f} m at the 95th percentile",
    flush=True,
  )
  what = (
    f"sub-policy: {cfg.seeds} seed(s) x {cfg.envs} envs x {cfg.updates} {cfg.algo} updates of {cfg.rollout} "
    f"steps ({cfg.steps_per_seed:,} env steps per seed)"
  )
  state, curves, timing = resumable(
    job, "subpolicy", cfg, trainer.init, trainer.run, key, CURVES, cfg.seeds, cfg.updates, None, what, args=(tasks,)
  )
  return jax.tree_util.tree_map(np.asarray, state.params), curves, timing, tasks


def search_psi(cfg: RoomNavConfig, env, play, sub_params, ctrl_params, model: brm.Model, key):
  """ψ_y by local search (BRM Eq. 5): each round scores the star of candidates around the current (ψ0, ψ1) by BRM's
  success on the same validation episodes and random draws (horizon min H, N the first), per seed, and moves to
  the best; (S, 2) and the rounds' log."""
  seeds = jax.tree_util.tree_leaves(sub_params)[0].shape[0]
  tasks = room_trainer.split_tasks(env, cfg.validation_seed, cfg.validation_episodes)
  n = cfg.n_values[0]

  def success(psi, k):  # psi (S, 2) -> (S,) validation success of BRM with those noise parameters
    models = jax.vmap(room_prior.with_psi, (None, 0))(model, psi)
    out, _ = jax.vmap(play, (0, 0, 0, None, 0, None, None))(
      sub_params, ctrl_params, models, tasks, jax.random.split(k, seeds), guided.BRM, n
    )
    return out.success.mean(-1)

  score = jax.jit(jax.vmap(success, (1, None), 1))  # candidates (S, C, 2) -> (S, C)
  psi = np.tile([[cfg.psi0, cfg.psi1]], (seeds, 1))
  log = []
  for r in range(cfg.psi_search_rounds):
    cands = np.stack([room_prior.psi_candidates(*p) for p in psi])  # (S, 5, 2)
    got = np.asarray(score(jnp.asarray(cands, jnp.float32), key))  # every round the same draws: candidates compare
    best = got.argmax(1)
    psi = cands[np.arange(seeds), best]
    log.append({"candidates": cands.tolist(), "success": got.tolist(), "chosen": psi.tolist()})
    print(
      f"[psi] round {r + 1}: "
      + "; ".join(
        f"seed {s}: ψ0 {p[0]:.4g}, ψ1 {p[1]:.3g} ({got[s, b]:.3f})" for s, (p, b) in enumerate(zip(psi, best))
      ),
      flush=True,
    )
  return psi, log


def run_roomnav(cfg: RoomNavConfig, job: Job):
  """Sub-policy → prior → ψ_y → LSTM controller → every policy on the test houses; writes the figures and table."""
  spec = job.spec
  k_sub, k_prior, k_psi, k_ctrl, k_eval = jax.random.split(jax.random.key(job.run.seed), 5)
  (job.out / "checkpoints").mkdir(exist_ok=True)
  sub_params, sub_curves, sub_t, tasks = train_subpolicy(cfg, job, k_sub)
  rate = cfg.seeds * cfg.steps_per_seed / max(sub_t["train_wall_s"], 1e-9)
  report_rate("subpolicy", sub_t, rate, "env steps")

  prior = jax.jit(lambda l: room_prior.learn_prior(cfg, spec, l, k_prior))(tasks.pool.params.layout)
  rooms = np.asarray(prior.rooms)
  agreement = room_prior.prior_agreement(spec, rooms)
  print(
    f"[prior] {cfg.prior} over {cfg.prior_houses} training houses: Spearman ρ with the hidden prior "
    f"{agreement['spearman']:.3f} over {agreement['pairs']} pairs",
    flush=True,
  )

  train_env = room_trainer.make_env(cfg, spec, cfg.controller.controller_horizon)
  sub_net, ctrl_net = nets(cfg, train_env)
  blank = jax.vmap(ctrl_net.init)(jax.random.split(k_ctrl, cfg.seeds))  # read by no policy but the controller
  val_env = room_trainer.make_env(cfg, spec, min(cfg.h_values))
  psi, psi_log = search_psi(cfg, val_env, guided.make_play(val_env, sub_net, ctrl_net), sub_params, blank, prior, k_psi)
  models = jax.vmap(room_prior.with_psi, (None, 0))(prior, jnp.asarray(psi, jnp.float32))

  C = cfg.controller
  pool = tasks.pool.params
  size = jax.tree_util.tree_leaves(pool)[0].shape[0]
  tasks_of = lambda k: jax.tree_util.tree_map(  # noqa: E731
    lambda x: x[jax.random.randint(k, (C.controller_envs,), 0, size)], pool
  )
  init, run = ctrl.make_trainer(C, guided.make_play(train_env, sub_net, ctrl_net), ctrl_net, tasks_of, cfg.n_values[0])
  what = (
    f"LSTM controller: {cfg.seeds} seed(s) x {C.controller_updates} A2C updates of {C.controller_envs} "
    f"episodes (H {C.controller_horizon}, N {cfg.n_values[0]})"
  )
  state, ctrl_curves, ctrl_t = resumable(
    job,
    "controller",
    cfg,
    init,
    run,
    k_ctrl,
    ctrl.CURVES,
    cfg.seeds,
    C.controller_updates,
    None,
    what,
    args=(jax.tree_util.tree_map(jnp.asarray, sub_params), models),
  )
  ctrl_params = jax.tree_util.tree_map(np.asarray, state.params)
  checkpoint.save(
    job.out / "checkpoints" / "roomnav.npz",
    {"subpolicy": sub_params, "controller": ctrl_params, "model": models._asdict()},
    {"task": "roomnav", "seed": job.run.seed, "config": dataclasses.asdict(cfg)},
  )

  summary, files = report(cfg, spec, sub_params, ctrl_params, models, k_eval, job.out)
  summary["prior"] = {
    "method": cfg.prior,
    "houses": cfg.prior_houses,
    **agreement,
    "learned": rooms.round(4).tolist(),
    "hidden": spec.room_affinity.tolist(),
  }
  summary["psi_search"] = {"start": [cfg.psi0, cfg.psi1], "chosen": psi.tolist(), "rounds": psi_log}
  summary["parameters"] = {
    "brm": spec.num_rooms * (spec.num_rooms + 1) // 2 + 2,
    "lstm_controller": guided.parameter_count(jax.tree_util.tree_map(lambda x: x[0], ctrl_params)),
    "subpolicy": guided.parameter_count(jax.tree_util.tree_map(lambda x: x[0], sub_params)),
  }
  plots.prior_plot(spec, rooms, agreement["spearman"], job.out / "prior.png")
  curves_plot({"subpolicy": sub_curves}, cfg.envs * cfg.rollout, job.out / "subpolicy_curves.png")
  np.savez_compressed(
    job.out / "curves.npz",
    **{f"subpolicy.{k}": v for k, v in sub_curves.items()},
    **{f"controller.{k}": v for k, v in ctrl_curves.items()},
  )
  summary["run"] = {
    "seeds": cfg.seeds,
    "subpolicy_env_steps_per_seed": cfg.steps_per_seed,
    "subpolicy": {**{k: round(v, 1) for k, v in sub_t.items()}, "env_steps_per_s": round(rate)},
    "controller": {k: round(v, 1) for k, v in ctrl_t.items()},
  }
  return summary, files + ["prior.png", "subpolicy_curves.png", "curves.npz", "checkpoints/"]


def policy_runs(cfg: RoomNavConfig) -> list:
  """[(name, policy index, N)]: random and the pure sub-policy once (N plays no part), BRM and the controller at
  every N (the first N keeps the plain name)."""
  out = [("random", guided.RANDOM, cfg.n_values[0]), ("pure_subpolicy", guided.PURE, cfg.n_values[0])]
  for i, n in enumerate(cfg.n_values):
    suffix = "" if i == 0 else f"_N{n}"
    out += [(f"brm{suffix}", guided.BRM, n), (f"lstm_controller{suffix}", guided.LSTM, n)]
  return out


def report(cfg: RoomNavConfig, spec: SceneSpec, sub_params, ctrl_params, models: brm.Model, key, out: Path):
  """Every policy on the same test episodes, `eval_episodes` per door bin (seeds vmapped), up to the longest H:
  (summary, files)."""
  t0 = time.perf_counter()
  env = room_trainer.make_env(cfg, spec, max(cfg.h_values))
  sub_net, ctrl_net = nets(cfg, env)
  play = jax.jit(jax.vmap(guided.make_play(env, sub_net, ctrl_net), (0, 0, 0, None, 0, None, None)))
  test = room_episodes.stratified(env, cfg.unseen_seed, cfg.eval_episodes, cfg.door_edges)
  tasks, which, share = test.tasks, test.which, test.share
  counts = np.bincount(which, minlength=len(share))
  print(
    "[eval] test episodes per door bin: "
    + ", ".join(f"{label} {n} (share of houses {w:.2f})" for label, n, w in zip(cfg.door_labels, counts, share))
    + f", from {test.drawn} houses",
    flush=True,
  )
  metres = np.asarray(jax.jit(lambda t: guided.spawn_metres(spec, t))(tasks))
  seeds = jax.tree_util.tree_leaves(sub_params)[0].shape[0]
  keys = jax.random.split(key, seeds)
  outcomes, steps, summary = {}, {}, {}
  for name, policy, n in policy_runs(cfg):
    o, s = play(sub_params, ctrl_params, models, tasks, keys, policy, n)
    outcomes[name] = jax.tree_util.tree_map(np.asarray, o)
    steps[name] = s
    summary[name] = room_eval.score(outcomes[name], cfg.h_values, which, share, metres, cfg.bins)
    print(
      f"[eval] {name}: " + ", ".join(f"H{h} {summary[name][f'H{h}']['success']:.3f}" for h in cfg.h_values), flush=True
    )
  n0 = cfg.n_values[0]
  comparisons = {f"brm − pure_subpolicy (N {n0})": {}, f"brm − lstm_controller (N {n0})": {}, "brm − random": {}}
  for h in cfg.h_values:
    for label, other in zip(comparisons, ("pure_subpolicy", "lstm_controller", "random")):
      comparisons[label][f"H{h}"] = room_eval.paired(outcomes["brm"], outcomes[other], h, which, share)
  names = [name for name, _, _ in policy_runs(cfg)]
  text = plots.table(summary, names, cfg.h_values, cfg.door_labels, cfg.bins, comparisons, seeds)
  (out / "table.md").write_text(text)
  print(text)
  groups = [
    (f"N = {n}", ["random", "pure_subpolicy", "brm" if i == 0 else f"brm_N{n}"]) for i, n in enumerate(cfg.n_values)
  ]
  plots.success_plot(
    summary,
    groups,
    cfg.h_values,
    cfg.door_labels,
    out / "success_vs_distance.png",
    "RoomNav on unseen houses: random, pure sub-policy, BRM (BRM Fig. 2)",
  )
  plots.success_plot(
    summary,
    [(f"N = {n0}", ["pure_subpolicy", "lstm_controller", "brm"])],
    cfg.h_values,
    cfg.door_labels,
    out / "controller_vs_brm.png",
    "BRM vs the LSTM controller (BRM Fig. 4)",
  )
  files = ["table.md", "success_vs_distance.png", "controller_vs_brm.png"]
  pick = _guided_episode(outcomes["brm"])
  if pick is not None:
    one = jax.tree_util.tree_map(lambda x: np.asarray(x[pick]), tasks)
    s = jax.tree_util.tree_map(lambda x: np.asarray(x[0, :, pick]), steps["brm"])
    alive = s.alive
    plots.trajectory_plot(
      spec,
      one,
      s.pose[alive],
      s.sub[alive],
      outcomes["brm"].log_posterior[0, pick],
      np.log(np.asarray(models.rooms[0])),
      f"BRM, seed 0, unseen house: find the "
      f"{spec.room_names[int(one.target)]} ({int(outcomes['brm'].steps[0, pick])} steps, "
      f"{int(outcomes['brm'].decisions[0, pick])} sub-tasks)",
      out / "trajectory.png",
    )
    files.append("trajectory.png")
  summary["roadmap_controller"] = graph_level(cfg, spec, env, models, key)
  plots.success_plot(
    summary["roadmap_controller"],
    [(f"N = {n}", [f"{p}_N{n}" for p in ("random", "pure_subpolicy", "brm")]) for n in cfg.n_values],
    cfg.h_values,
    cfg.door_labels,
    out / "roadmap.png",
    "Graph level, the roadmap go-to controller as the sub-policy (no physics)",
  )
  files.append("roadmap.png")
  summary["comparisons"] = comparisons
  summary["distance_bins"] = cfg.bins
  summary["door_bins"] = {"labels": cfg.door_labels, "share": share.round(4).tolist(), "houses_drawn": test.drawn}
  summary["eval_s"] = round(time.perf_counter() - t0, 1)
  return summary, files


def graph_level(cfg: RoomNavConfig, spec: SceneSpec, env, models: brm.Model, key) -> dict:
  """random, the pure sub-policy and BRM at every N with the roadmap go-to controller on `roadmap_episodes` test
  houses (each seed's model): {f"{policy}_N{n}": score}."""
  horizon = max(cfg.h_values)
  crossings = roadmap.crossings_for(spec, horizon)
  tasks = jax.jit(lambda: room_trainer.split_tasks(env, cfg.unseen_seed, cfg.roadmap_episodes))()
  metres = np.asarray(jax.jit(lambda t: guided.spawn_metres(spec, t))(tasks))
  which = room_episodes.bin_of(
    np.asarray(jax.jit(jax.vmap(lambda p: room_episodes.spawn_doors(spec, p)))(tasks)), cfg.door_edges
  )
  share = np.bincount(which, minlength=len(cfg.door_edges)) / which.size  # a plain sample: weights = frequencies
  episodes = jax.jit(jax.vmap(lambda p, k: roadmap.episode_of(spec, p, k, crossings)))(
    tasks, jax.random.split(jax.random.fold_in(key, 1), cfg.roadmap_episodes)
  )
  play = jax.jit(jax.vmap(roadmap.make_play(horizon, spec.num_rooms), (0, None, None, None)))
  out = {}
  for n in cfg.n_values:
    for name, policy in (("random", roadmap.RANDOM), ("pure_subpolicy", roadmap.PURE), ("brm", roadmap.BRM)):
      success, steps, decisions = play(models, episodes, policy, n)
      out[f"{name}_N{n}"] = room_eval.score(
        guided.Outcome(success, steps, decisions, None), cfg.h_values, which, share, metres, cfg.bins
      )
  print(
    "[graph level] " + ", ".join(f"{k} H{horizon} {v[f'H{horizon}']['success']:.3f}" for k, v in out.items()),
    flush=True,
  )
  return out


def _guided_episode(outcome) -> int | None:
  """The quickest successful BRM episode of seed 0 with at least 3 sub-tasks (re-planned at least twice: what Fig.
  3 shows), else the quickest success."""
  ok, steps = np.asarray(outcome.success[0]), np.asarray(outcome.steps[0])
  if not ok.any():
    return None
  planned = ok & (np.asarray(outcome.decisions[0]) >= 3)
  return int(np.argmin(np.where(planned if planned.any() else ok, steps, np.iinfo(np.int32).max)))


def load(path: Path, spec: SceneSpec):
  """(RoomNavConfig, trained arrays, seed) from a run directory or its checkpoint; CheckpointError if foreign."""
  cfg, ((f, meta),) = read_run(path, RoomNavConfig, "roomnav", pattern="roomnav.npz")
  env = room_trainer.make_env(cfg, spec, cfg.train_horizon)
  sub_net, ctrl_net = nets(cfg, env)
  seeds = lambda init: jax.eval_shape(lambda k: jax.vmap(init)(jax.random.split(k, cfg.seeds)), jax.random.key(0))  # noqa: E731
  like = {
    "subpolicy": seeds(sub_net.init),
    "controller": seeds(ctrl_net.init),
    "model": {
      k: jax.ShapeDtypeStruct((cfg.seeds,) + v.shape, v.dtype)
      for k, v in jax.eval_shape(lambda: brm.mle_prior(spec, room_trainer.split_tasks(env, 0, 1).layout))
      ._asdict()
      .items()
    },
  }
  return cfg, checkpoint.load(f, like)[0], meta.get("seed")


def evaluate(loaded, spec: SceneSpec, episodes, seed, out: Path):
  """jaxnav.eval's step: re-scores a run's sub-policies, controllers and models -> (summary, files)."""
  cfg, trained, run_seed = loaded
  cfg = dataclasses.replace(cfg, eval_episodes=episodes or cfg.eval_episodes)
  seed = seed if seed is not None else (run_seed or 0)
  print(f"jaxnav.eval: roomnav ({cfg.seeds} seed(s), {cfg.eval_episodes} episodes per door bin) -> {out}", flush=True)
  key = jax.random.split(jax.random.key(seed), 5)[4]
  models = brm.Model(**{k: jnp.asarray(v) for k, v in trained["model"].items()})
  summary, files = report(cfg, spec, trained["subpolicy"], trained["controller"], models, key, out)
  summary["run"] = {"seeds": cfg.seeds, "eval_episodes": cfg.eval_episodes, "seed": seed}
  return summary, files


class RoomNavStudy(Study):
  """--task roomnav: BRM's study (sub-policy, prior, ψ's search, the LSTM controller, scoring by horizon)."""

  config, agents, resumable, scored = RoomNavConfig, ("brm",), True, True

  validate, train = staticmethod(validate), staticmethod(run_roomnav)
  load, score = staticmethod(load), staticmethod(evaluate)

  def checkpoints(self, cfg: RoomNavConfig) -> list:
    return [(name, cfg) for name in RUNS]


ROOMNAV = RoomNavStudy()
