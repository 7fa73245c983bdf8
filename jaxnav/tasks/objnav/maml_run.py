"""`python -m jaxnav.train --task objnav --meta maml`: text-MAML in the MJX houses for `seeds` seeds vmapped, as a
resumable run, from a navigating PPO start (with --start-steps) and in each success setting (a Done, or success on
sight); the three scenarios × four methods adapted and scored, the paired verdicts, the adaptation curves, and (with
--grid-*) the vmapped (N, α, β) grid search."""

import dataclasses
import itertools
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import checkpoint, plots, tables
from jaxnav.algos import text_maml
from jaxnav.algos.text_maml import METHODS
from jaxnav.fit import SEED_AXES
from jaxnav.nn.actor_critic import canonical_agent
from jaxnav.spec import SceneSpec
from jaxnav.tasks.objnav import maml as om
from jaxnav.tasks.objnav.checks import check_searchable, validate_meta
from jaxnav.tasks.objnav.config import SUCCESS_SETTINGS, MetaConfig, grid_points, start_config
from jaxnav.tasks.objnav.run import check_start, given_starts, train_starts
from jaxnav.tasks.objnav.trainer import make_env, make_net, without_done
from jaxnav.workflow import Job, Study, resumable

FIELDS = {"success": "%", "spl": "%"}
# text-MAML Table 1 (Matterport3D), its global model Ours(glo), mean of the four scene types: success / SPL (%)
PAPER = {
  "name": "text-MAML Ours(glo) (Matterport3D)",
  "unseen_target": "25.4 / 14.5",
  "unseen_scene_type": "28.2 / 13.5",
  "both_unseen": "26.5 / 11.9",
}


def setting_name(setting: str) -> str:
  """The resumable name of a success setting's meta-training (the Done setting's is `maml`)."""
  return "maml" if setting == "done" else f"maml_{setting}"


def setting_env(cfg: MetaConfig, spec, setting: str):
  """(env, net) of a success setting: on sight, the env ends an episode when the target comes into view and the
  network's Done is masked."""
  env = make_env(cfg.scenes, spec, cfg.scenes.train_horizon, auto_success=setting == "auto")
  net = make_net(cfg.network, cfg.priors, spec, env.num_actions, "plain")
  return env, without_done(net) if setting == "auto" else net


def checkpoints(cfg: MetaConfig) -> list:
  start = [("start_plain", start_config(cfg, cfg.maml.seeds))] if cfg.start.start_steps else []
  return start + [(setting_name(s), cfg) for s in cfg.success]


def summarise(results: dict) -> dict:
  """summary.json's body (text_maml.summarise): greedy success and SPL after adaptation per method and scenario,
  MAML's paired claims on both; and each method's share of evaluation episodes whose greedy actions its adaptation
  changed ("changed": where Algorithm 2 stopped against before its first update, over seeds, tasks and
  episodes)."""
  summary = text_maml.summarise(results, om.SCENARIOS, tuple(FIELDS), tuple(FIELDS))
  for scenario in om.SCENARIOS:
    for method in METHODS:
      curve = results[scenario][method]
      before = np.asarray(curve["actions"])[..., 0, :]  # (S, tasks, episodes)
      summary[method][scenario]["changed"] = float((text_maml.final(curve, "actions") != before).mean())
  return summary


def changed_table(summary: dict) -> str:
  """table.md's lines: the share of episodes whose greedy actions each method's adaptation changed."""
  lines = [
    "",
    "## Episodes whose greedy actions adaptation changed (where Algorithm 2 stopped against before it; %)",
    "",
    "| scenario | " + " | ".join(METHODS) + " |",
    "|---" * (len(METHODS) + 1) + "|",
  ]
  for scenario in om.SCENARIOS:
    cells = [f"{100 * summary[m][scenario]['changed']:.1f}" for m in METHODS]
    lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"


def table(summary: dict, cfg: MetaConfig, setting: str) -> str:
  """table.md's part of one success setting: success / SPL (%) after adaptation per scenario and method, the
  paper's beside, and the verdicts."""
  tm = cfg.maml
  budget = (
    f"Algorithm 2 stopped where the task's validation success was best (scored every {tm.score_every}, at most "
    f"{tm.adapt_updates} updates)"
    if cfg.adapt_stop == "validation"
    else f"{tm.adapt_updates} adaptation updates"
  )
  title = (
    f"# objnav text-MAML, {SUCCESS_SETTINGS[setting]}: success / SPL (%) after {budget} of {tm.trajectories} "
    f"episodes (no_adapt: none), greedy, {tm.eval_tasks} tasks × {tm.task_episodes} episodes per scenario"
  )
  return tables.table(summary, om.SCENARIOS, FIELDS, tuple(FIELDS), title, PAPER) + changed_table(summary)


def grid_search(cfg: MetaConfig, env, net, key, houses, val_houses, start=None) -> dict:
  """text-MAML §IV: every (α, β) meta-trained in one vmapped program from the same start (`start`: one network's
  parameters; None: fresh), scored at each N by the success after adaptation on validation tasks: {"alpha",
  "beta", "N", "success" (N, points), "best"}."""
  alphas, betas, ns = grid_points(cfg)
  points = list(itertools.product(alphas, betas))
  a, b = (jnp.asarray([p[i] for p in points], jnp.float32) for i in (0, 1))
  k_init, k_val = jax.random.split(key)
  state = jax.jit(jax.vmap(partial(om.init, net), (None, 0, 0, None), SEED_AXES))(k_init, a, b, start)
  advance = jax.jit(
    lambda st, n, h: jax.vmap(lambda s, beta: om.advance(cfg, env, net, s, n, h, beta), (SEED_AXES, 0), (SEED_AXES, 0))(
      st, b
    ),
    static_argnums=1,
  )
  score = jax.jit(jax.vmap(lambda meta, h: om.validate(cfg, env, net, meta, k_val, h), (0, None)))
  success, done = [], 0
  for n in ns:
    state, _ = advance(state, n - done, houses)
    done = n
    success.append([float(s) for s in score(state.params["maml"], val_houses)])
    print(
      f"[grid] N = {n}: " + ", ".join(f"α {p[0]:g} β {p[1]:g}: {s:.3f}" for p, s in zip(points, success[-1])),
      flush=True,
    )
  best = np.unravel_index(int(np.argmax(success)), (len(ns), len(points)))
  return {
    "points": [{"alpha": p[0], "beta": p[1]} for p in points],
    "N": ns,
    "success": success,
    "best": {
      "N": ns[best[0]],
      "alpha": points[best[1]][0],
      "beta": points[best[1]][1],
      "success": success[best[0]][best[1]],
    },
  }


def grid_table(grid: dict, setting: str) -> str:
  head = [f"α {p['alpha']:g}, β {p['beta']:g}" for p in grid["points"]]
  lines = [
    f"## text-MAML §IV grid search, {SUCCESS_SETTINGS[setting]}: success after adaptation on validation tasks (seen "
    "scene types and targets, new houses; seed 0)",
    "",
    "| N | " + " | ".join(head) + " |",
    "|---" * (len(head) + 1) + "|",
  ]
  lines += [
    f"| {n} | " + " | ".join(f"{100 * s:.1f}" for s in row) + " |" for n, row in zip(grid["N"], grid["success"])
  ]
  b = grid["best"]
  return (
    "\n".join(lines) + f"\n\nbest: N = {b['N']}, α = {b['alpha']:g}, β = {b['beta']:g} ({100 * b['success']:.1f} %)\n"
  )


def train_setting(cfg: MetaConfig, job: Job, setting: str, houses, test_houses, val_houses, start, k_train, k_eval):
  """One success setting: meta-training and the plain agent from `start` (params (S, ...) or None), resumably, then
  every method adapted on the scenarios (stopping on val_houses' episodes with --adapt-stop validation): (results,
  curves, params, timing)."""
  env, net = setting_env(cfg, job.spec, setting)
  tm = cfg.maml

  def init(keys, h):
    return jax.vmap(lambda k, s: om.init(net, k, tm.inner_lr, tm.outer_lr, s), out_axes=SEED_AXES)(keys, start)

  def run(st, n, h):
    return jax.vmap(lambda s: om.advance(cfg, env, net, s, n, h, tm.outer_lr), (SEED_AXES,), (SEED_AXES, 0))(st)

  what = (
    f"{SUCCESS_SETTINGS[setting]}: {tm.seeds} seed(s) x {tm.iterations} meta-updates of {tm.meta_batch} tasks x "
    f"{tm.trajectories} episodes x {tm.inner_steps + 1} (inner + outer), the plain agent on as many"
    + (", both from the trained start" if start is not None else "")
  )
  name = setting_name(setting)
  state, curves, timing = resumable(
    job,
    name,
    cfg,
    init,
    run,
    jax.random.split(k_train, tm.seeds),
    text_maml.CURVES,
    tm.seeds,
    tm.iterations,
    None,
    what,
    args=(houses,),
  )
  print(
    f"[{name}] adapting {len(METHODS)} methods on {len(om.SCENARIOS)} scenarios x {tm.eval_tasks} tasks ...", flush=True
  )
  t0 = time.perf_counter()
  seeds = jax.random.split(k_eval, tm.seeds)
  lrs, chosen = chosen_lrs(cfg, env, net, state.params, seeds, val_houses) if cfg.adapt_lrs else (None, None)
  evaluate = lambda p, k, lr: om.evaluate(  # noqa: E731
    cfg, env, net, p, k, test_houses, jax.random.fold_in(k, 1), val_houses, lr
  )
  results = jax.jit(jax.vmap(evaluate))(state.params, seeds, lrs)
  results = jax.tree_util.tree_map(np.asarray, results)  # waits for it
  timing["eval_s"] = time.perf_counter() - t0
  episodes = tm.seeds * tm.iterations * tm.episodes_per_update
  timing["episodes_per_s"] = episodes / max(timing["train_wall_s"], 1e-9)
  return results, curves, jax.tree_util.tree_map(np.asarray, state.params), timing, chosen


def chosen_lrs(cfg: MetaConfig, env, net, params, seeds, val_houses):
  """Algorithm 2's α for finetune (scratch takes it too) and for maml, each seed's own, chosen on validation among
  --adapt-lrs: the one whose validation success is best where Algorithm 2 stops (the first of equals): ({method:
  (S,) α}, summary record)."""
  candidates = np.asarray([float(a) for a in cfg.adapt_lrs])
  alphas = jnp.asarray(candidates, jnp.float32)
  score = lambda p, k: om.lr_curves(cfg, env, net, p, jax.random.fold_in(k, 2), val_houses, alphas)  # noqa: E731
  curves = jax.tree_util.tree_map(np.asarray, jax.jit(jax.vmap(score))(params, seeds))  # {method: (S, A, P)}
  # (S, A): each α's validation success where Algorithm 2 would stop: its best point, or its last
  best = {m: c.max(-1) if cfg.adapt_stop == "validation" else c[..., -1] for m, c in curves.items()}
  lrs = {m: candidates[np.argmax(b, -1)] for m, b in best.items()}
  record = {
    m: {"candidates": candidates.tolist(), "validation_success": b.tolist(), "chosen": lrs[m].tolist()}
    for m, b in best.items()
  }
  print("[alpha] chosen on validation: " + ", ".join(f"{m} {lrs[m].tolist()}" for m in lrs), flush=True)
  return {m: jnp.asarray(v, jnp.float32) for m, v in lrs.items()}, record


def run_maml(cfg: MetaConfig, job: Job):
  """Trains the PPO start (with --start-steps, gated), then per success setting meta-trains (and trains the plain
  agent) resumably and adapts every method on the scenarios; writes the tables, the adaptation and training curves,
  the grid (in the first setting) and the parameters."""
  k_houses, k_test, k_val, k_train, k_eval, k_grid = jax.random.split(jax.random.key(job.run.seed), 6)
  env = make_env(cfg.scenes, job.spec, cfg.scenes.train_horizon)
  draw = jax.jit(partial(om.houses, cfg, env))
  houses, test_houses, val_houses = (draw(k) for k in (k_houses, k_test, k_val))
  check_searchable(cfg, job.spec, test_houses.search, val_houses.search)  # the flags' probe drew other houses
  names = {"plain": "start_plain"} if cfg.start.start_steps else {}
  starts, gate, timing, files = train_starts(
    start_config(cfg, cfg.maml.seeds), job, names, jax.random.fold_in(k_train, 1), k_eval
  )
  if gate is not None and not gate["passed"]:  # the start does not navigate: nothing is meta-trained on it
    return {"pilot_gate": gate, "run": {"seeds": cfg.maml.seeds, **timing}}, files
  if not cfg.start.start_steps:
    starts = given_starts(cfg.start.start_from, job.spec, cfg.network, cfg.scenes.held_out_targets, cfg.maml.seeds)
  start = starts.get("plain")
  summary, text, arrays, params = {}, [], {}, {}
  for setting in cfg.success:
    results, curves, params[setting], timing[setting], chosen = train_setting(
      cfg, job, setting, houses, test_houses, val_houses, start, k_train, k_eval
    )
    summary[setting] = summarise(results)
    if chosen is not None:
      summary[setting]["adapt_lr"] = chosen
    text.append(table(summary[setting], cfg, setting))
    plots.maml_adaptation(
      results,
      om.SCENARIOS,
      job.out / f"adaptation_{setting}.png",
      f"objnav text-MAML ({setting}): greedy success",
      every=cfg.maml.score_every,
    )
    plots.maml_training(curves, job.out / f"meta_training_{setting}.png", "episodic A2C (no_adapt's agent)")
    arrays.update({f"{setting}.{k}": v for k, v in curves.items()})
    kept = [f for f in results[om.SCENARIOS[0]]["maml"] if f != "actions"]  # the fields, their validation scores
    arrays.update({f"{setting}.{s}.{m}.{f}": results[s][m][f] for s in om.SCENARIOS for m in METHODS for f in kept})
    files += [f"adaptation_{setting}.png", f"meta_training_{setting}.png"]
  if cfg.grid_inner_lr:
    t0 = time.perf_counter()
    env, net = setting_env(cfg, job.spec, cfg.success[0])
    first = None if start is None else jax.tree_util.tree_map(lambda x: x[0], start)
    summary["grid"] = grid_search(cfg, env, net, k_grid, houses, val_houses, first)
    timing["grid_s"] = time.perf_counter() - t0
    text.append(grid_table(summary["grid"], cfg.success[0]))
  text = "\n".join(text)
  (job.out / "table.md").write_text(text)
  print(text)
  np.savez_compressed(job.out / "curves.npz", **arrays)
  (job.out / "checkpoints").mkdir(exist_ok=True)
  checkpoint.save(
    job.out / "checkpoints" / "maml.npz",
    params,
    {"task": "objnav", "meta": "maml", "seed": job.run.seed, "config": dataclasses.asdict(cfg)},
  )
  if gate is not None:
    summary["pilot_gate"] = gate
  summary["run"] = {
    "seeds": cfg.maml.seeds,
    "meta_training_episodes_per_seed": cfg.maml.iterations * cfg.maml.episodes_per_update,
    **jax.tree_util.tree_map(lambda v: round(v, 2), timing),
  }
  return summary, ["table.md", "curves.npz", "checkpoints/maml.npz"] + files


class MamlStudy(Study):
  """--task objnav --meta maml: text-MAML in the MJX houses."""

  config, agents, resumable = MetaConfig, ("plain",), True
  agent_name = staticmethod(canonical_agent)  # "a2c": the plain network's old name

  def validate(self, cfg: MetaConfig, spec: SceneSpec) -> None:
    """The config's checks, then the start it will load."""
    validate_meta(cfg, spec)
    check_start(cfg, spec)

  train, checkpoints = staticmethod(run_maml), staticmethod(checkpoints)


MAML = MamlStudy()
