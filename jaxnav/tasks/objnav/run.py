"""`python -m jaxnav.train --task objnav`: actor-critic agents trained in the batched MJX houses as resumable runs,
then scored on the three splits beside the random policy and on the MuJoCo C twin; and loading them for jaxnav.eval."""
import dataclasses
import time
from pathlib import Path

import jax
import numpy as np

from jaxnav import checkpoint, devices
from jaxnav.config import from_dict
from jaxnav.spec import SceneSpec
from jaxnav.tasks.objnav import evaluate as ev
from jaxnav.tasks.objnav import plots
from jaxnav.tasks.objnav.config import ObjNavConfig, validate
from jaxnav.tasks.objnav.splits import SPLITS, held_out, optimal_steps, split_tasks
from jaxnav.tasks.objnav.trainer import CURVES, make_env, make_net, make_trainer
from jaxnav.workflow import Job, Task, resumable


def checkpoints(cfg: ObjNavConfig) -> list:
  return [(algo, cfg) for algo in cfg.algo]


def state_sharding(job: Job, like):
  """The env batch (axis 1 of the per-seed env state) split over --devices; parameters replicated."""
  if job.run.devices == 1:
    return None
  split = devices.batch_sharding(job.run.devices, like.env, axis=1)
  whole = devices.replicated(split, like)
  return whole._replace(env=split)


def train_algo(cfg: ObjNavConfig, job: Job, algo: str, key, tasks):
  """Trains every seed of one algorithm, resumably: (params (S, ...), curves, timing)."""
  trainer = make_trainer(cfg, job.spec, algo, shards=job.run.devices)
  sharding = state_sharding(job, jax.eval_shape(trainer.init, key, tasks))
  what = (f"{cfg.seeds} seed(s) x {cfg.envs} envs x {cfg.updates} updates of {cfg.rollout} steps "
          f"({cfg.steps_per_seed:,} env steps per seed)")
  state, curves, timing = resumable(job, algo, cfg, trainer.init, trainer.run, key, CURVES, cfg.seeds, cfg.updates,
                                    sharding, what, args=(tasks,))
  return devices.to_host(state.params), curves, {k: round(v, 2) for k, v in timing.items()}


def run_study(cfg: ObjNavConfig, job: Job):
  """Trains each algorithm (the same houses and seed keys), saves, evaluates, plots: (summary, files)."""
  k_train, k_eval = jax.random.split(jax.random.key(job.run.seed))
  trainer = make_trainer(cfg, job.spec, cfg.algo[0])
  tasks = jax.jit(trainer.tasks)()  # the training pool and its optimal path lengths, shared by the algorithms
  steps = optimal_steps(job.spec, np.asarray(tasks.optimal))
  print(f"training tasks: {cfg.scenes.pool} houses; optimal path {np.median(steps):.0f} moves median, "
        f"{np.percentile(steps, 95):.0f} at the 95th percentile (horizon {cfg.scenes.train_horizon})", flush=True)
  trained, curves, timing = {}, {}, {}
  (job.out / "checkpoints").mkdir(exist_ok=True)
  for algo in cfg.algo:
    params, curves[algo], t = train_algo(cfg, job, algo, k_train, tasks)
    if not devices.is_primary():
      continue
    rate = cfg.seeds * cfg.steps_per_seed / max(t["train_wall_s"], 1e-9)
    print(f"[{algo}] trained in {t['train_wall_s']:.1f} s after {t['compile_s']:.1f} s compiling "
          f"({rate:,.0f} env steps/s)", flush=True)
    checkpoint.save(job.out / "checkpoints" / f"{algo}.npz", params,
                    {"task": "objnav", "policy": algo, "seed": job.run.seed, "config": dataclasses.asdict(cfg)})
    trained[algo] = params
    timing[algo] = {**t, "env_steps_per_s": round(rate)}
  if not devices.is_primary():
    return None, []
  np.savez_compressed(job.out / "curves.npz", **{f"{a}.{k}": v for a, c in curves.items() for k, v in c.items()})
  summary, files = report(cfg, job.spec, trained, k_eval, job.out) if cfg.eval_episodes else ({}, [])
  plots.curves_plot(curves, cfg.envs * cfg.rollout, job.out / "curves.png",
                    summary.get("random", {}).get("seen_scenes"))
  summary["run"] = {"seeds": cfg.seeds, "env_steps_per_seed": cfg.steps_per_seed, **timing}
  return summary, files + ["curves.png", "curves.npz", "checkpoints/"]


def report(cfg: ObjNavConfig, spec: SceneSpec, trained: dict, key, out: Path):
  """Scores {algo: params (S, ...)} and the random policy on the same episodes of every split; writes table.md and
  trajectories.png; returns (summary, files). summary[agent][split][field]; also per room type and the C twin."""
  env = make_env(cfg, spec, cfg.scenes.eval_horizon)
  net = make_net(cfg, spec, env.num_actions)
  unseen = held_out(spec, cfg.scenes.held_out_targets)
  seeds, n = cfg.seeds, cfg.eval_episodes
  play = ev.make_play(env, net)
  first = next(iter(trained.values()))  # the random policy runs the same program; its parameters go unread
  summary, rooms, c_twin = {}, {}, {}
  t0 = time.perf_counter()
  for i, split in enumerate(SPLITS):
    tasks = jax.jit(lambda: split_tasks(env, split, n, unseen, cfg.scenes.unseen_seed))()
    facts = ev.episode_facts(env, tasks)
    keys = jax.random.split(jax.random.fold_in(key, i), seeds)
    outcomes = {"random": play(first, tasks, keys, ev.MODES.index("random"))}
    for algo, params in trained.items():
      outcomes[algo] = play(params, tasks, keys, ev.MODES.index("greedy"))
      outcomes[f"{algo}_sampled"] = play(params, tasks, keys, ev.MODES.index("sampled"))
    for agent, episodes in outcomes.items():
      summary.setdefault(agent, {})[split] = ev.score(episodes, facts)
      rooms.setdefault(agent, {})[split] = ev.by_room(episodes, facts, spec.room_names)
    print(f"[eval] {split}: " + ", ".join(f"{a} {summary[a][split]['success']:.3f}" for a in outcomes), flush=True)
    if split == "unseen_scenes" and trained and cfg.trajectories:
      best = next(iter(trained))
      ok = np.asarray(outcomes[best].success[0])
      picks = list(np.flatnonzero(ok)[:(cfg.trajectories + 1) // 2]) + list(np.flatnonzero(~ok)[:cfg.trajectories // 2])
      plots.trajectories_plot(env.spec, tasks, jax.tree_util.tree_map(np.asarray, outcomes[best]), facts, picks,
                              out / "trajectories.png", f"{best}, greedy, unseen_scenes (seed 0)")
    if split == "unseen_scenes" and cfg.c_twin_episodes:
      few = jax.tree_util.tree_map(lambda x: x[:cfg.c_twin_episodes], tasks)
      for algo, params in trained.items():
        c = ev.c_twin(env, net, params, few)
        mjx_ok = np.asarray(outcomes[algo].success)[:, :cfg.c_twin_episodes]
        c_twin[algo] = {"episodes": int(mjx_ok.size), "same_outcome": float((mjx_ok == c.success).mean())}
        c_twin[algo]["mjx_success"], c_twin[algo]["mjx_success_ci"] = ev.mean_ci(mjx_ok)
        c_twin[algo]["c_success"], c_twin[algo]["c_success_ci"] = ev.mean_ci(c.success)
        print(f"[c twin] {algo}: MJX {c_twin[algo]['mjx_success']:.3f}, C {c_twin[algo]['c_success']:.3f}, same "
              f"outcome in {100 * c_twin[algo]['same_outcome']:.1f} % of {c_twin[algo]['episodes']}", flush=True)
  text = plots.table(summary, seeds, n, c_twin, rooms)
  (out / "table.md").write_text(text)
  print(text)
  summary = {**summary, "by_target_room": rooms, "c_twin": c_twin, "eval_s": round(time.perf_counter() - t0, 1)}
  return summary, ["table.md"] + (["trajectories.png"] if trained and cfg.trajectories else [])


def load(path: Path, spec: SceneSpec):
  """(ObjNavConfig, {algo: params}, seed) from a run directory or one checkpoint file; CheckpointError if foreign."""
  files = sorted((path / "checkpoints").glob("*.npz")) if path.is_dir() else [path]
  if not files:
    raise checkpoint.CheckpointError(f"{path}: no checkpoints/*.npz in this run directory")
  trained, cfg, seed = {}, None, None
  for f in files:
    meta = checkpoint.read_meta(f)
    if meta.get("task") != "objnav":
      raise checkpoint.CheckpointError(f"{f}: a checkpoint of task {meta.get('task')!r}, not objnav")
    try:
      c = from_dict(ObjNavConfig, meta["config"])
    except (KeyError, TypeError) as e:
      raise checkpoint.CheckpointError(f"{f}: its config does not fit this version of jaxnav ({e})") from None
    if cfg is not None and c != cfg:
      raise checkpoint.CheckpointError(f"{f}: trained with another config than {files[0]}")
    cfg, seed = c, meta.get("seed")
    trainer = make_trainer(c, spec, meta.get("policy", "a2c"))
    like = jax.eval_shape(lambda k: jax.vmap(trainer.net.init)(jax.random.split(k, c.seeds)), jax.random.key(0))
    trained[meta.get("policy", f.stem)], _ = checkpoint.load(f, like)
  return cfg, trained, seed


def evaluate(loaded, spec: SceneSpec, episodes, seed, out: Path):
  """jaxnav.eval's step: re-scores loaded checkpoints -> (summary, output files)."""
  cfg, trained, run_seed = loaded
  cfg = dataclasses.replace(cfg, eval_episodes=episodes or cfg.eval_episodes or ObjNavConfig().eval_episodes)
  seed = seed if seed is not None else (run_seed or 0)
  print(f"jaxnav.eval: {', '.join(trained)} ({cfg.seeds} seed(s), {cfg.eval_episodes} episodes per split) -> {out}",
        flush=True)
  summary, files = report(cfg, spec, trained, jax.random.split(jax.random.key(seed))[1], out)
  summary["run"] = {"seeds": cfg.seeds, "eval_episodes": cfg.eval_episodes, "seed": seed,
                    "config": dataclasses.asdict(cfg)}
  return summary, files


STUDY = Task(ObjNavConfig, validate, run_study, agents=("actor_critic",), resumable=True,
             shards=lambda cfg: (cfg.envs // cfg.learning.minibatches, "envs per PPO minibatch") if "ppo" in cfg.algo
             else (cfg.envs, "envs per seed"), checkpoints=checkpoints, load=load, evaluate=evaluate)
