"""`python -m jaxnav.train --task objnav --meta maml`: text-MAML in the MJX houses for `seeds` seeds vmapped, as a
resumable run; the three scenarios × four methods adapted and scored, the paired verdicts, the adaptation curves,
and (with --grid-*) the vmapped (N, α, β) grid search."""

import dataclasses
import itertools
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import checkpoint, plots
from jaxnav.algos import text_maml
from jaxnav.algos.text_maml import METHODS
from jaxnav.tasks.objnav import maml as om
from jaxnav.tasks.objnav.config import MetaConfig, grid_points, validate_meta
from jaxnav.tasks.objnav.trainer import make_env, make_net
from jaxnav.workflow import Job, Task, resumable

FIELDS = {"success": "%", "spl": "%"}
# text-MAML Table 1 (Matterport3D), its global model Ours(glo), mean of the four scene types: success / SPL (%)
PAPER = {
  "name": "text-MAML Ours(glo) (Matterport3D)",
  "unseen_target": "25.4 / 14.5",
  "unseen_scene_type": "28.2 / 13.5",
  "both_unseen": "26.5 / 11.9",
}


def checkpoints(cfg: MetaConfig) -> list:
  return [("maml", cfg)]


def summarise(results: dict) -> dict:
  """summary.json's body (text_maml.summarise): greedy success and SPL after adaptation per method and scenario,
  MAML's paired claims on both."""
  return text_maml.summarise(results, om.SCENARIOS, tuple(FIELDS), tuple(FIELDS))


def table(summary: dict, cfg: MetaConfig) -> str:
  """table.md: success / SPL (%) after adaptation per scenario and method, the paper's beside, and the verdicts."""
  title = (
    f"# objnav text-MAML: success / SPL (%) after {cfg.maml.adapt_updates} adaptation updates of "
    f"{cfg.maml.trajectories} episodes (no_adapt: none), greedy, {cfg.maml.eval_tasks} tasks × "
    f"{cfg.maml.task_episodes} episodes per scenario"
  )
  return text_maml.table(summary, om.SCENARIOS, FIELDS, tuple(FIELDS), title, PAPER)


def grid_search(cfg: MetaConfig, env, net, key, houses, val_houses) -> dict:
  """text-MAML §IV: every (α, β) meta-trained in one vmapped program from the same start, scored at each N by the
  success after adaptation on validation tasks: {"alpha", "beta", "N", "success" (N, points), "best"}."""
  alphas, betas, ns = grid_points(cfg)
  points = list(itertools.product(alphas, betas))
  a, b = (jnp.asarray([p[i] for p in points], jnp.float32) for i in (0, 1))
  k_init, k_val = jax.random.split(key)
  state = jax.jit(jax.vmap(partial(om.init, net), (None, 0, 0), om.AXES))(k_init, a, b)
  advance = jax.jit(
    lambda st, n, h: jax.vmap(lambda s, beta: om.advance(cfg, env, net, s, n, h, beta), (om.AXES, 0), (om.AXES, 0))(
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


def grid_table(grid: dict) -> str:
  head = [f"α {p['alpha']:g}, β {p['beta']:g}" for p in grid["points"]]
  lines = [
    "## text-MAML §IV grid search: success after adaptation on validation tasks (seen scene types and "
    "targets, new houses; seed 0)",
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


def run_maml(cfg: MetaConfig, job: Job):
  """Meta-trains (and trains the plain agent) resumably, adapts every method on the scenarios, writes the tables,
  the adaptation and training curves, the grid and the parameters."""
  env = make_env(cfg, job.spec, cfg.scenes.train_horizon)
  net = make_net(cfg, job.spec, env.num_actions, "plain")
  k_houses, k_test, k_val, k_train, k_eval, k_grid = jax.random.split(jax.random.key(job.run.seed), 6)
  houses, test_houses, val_houses = (jax.jit(partial(om.houses, cfg, env.spec))(k) for k in (k_houses, k_test, k_val))
  tm = cfg.maml
  init = lambda keys, h: jax.vmap(partial(om.init, net), (0, None, None), om.AXES)(keys, tm.inner_lr, tm.outer_lr)  # noqa: E731

  def run(st, n, h):
    return jax.vmap(lambda s: om.advance(cfg, env, net, s, n, h, tm.outer_lr), (om.AXES,), (om.AXES, 0))(st)

  what = (
    f"{cfg.maml.seeds} seed(s) x {cfg.maml.iterations} meta-updates of {cfg.maml.meta_batch} tasks x "
    f"{cfg.maml.trajectories} episodes x {cfg.maml.inner_steps + 1} (inner + outer), the plain agent on as many"
  )
  state, curves, timing = resumable(
    job,
    "maml",
    cfg,
    init,
    run,
    jax.random.split(k_train, cfg.maml.seeds),
    text_maml.CURVES,
    cfg.maml.seeds,
    cfg.maml.iterations,
    None,
    what,
    args=(houses,),
  )
  print(
    f"[maml] adapting {len(METHODS)} methods on {len(om.SCENARIOS)} scenarios x {cfg.maml.eval_tasks} tasks ...",
    flush=True,
  )
  t0 = time.perf_counter()
  seeds = jax.random.split(k_eval, cfg.maml.seeds)
  results = jax.jit(jax.vmap(lambda p, k: om.evaluate(cfg, env, net, p, k, test_houses, jax.random.fold_in(k, 1))))(
    state.params, seeds
  )
  results = jax.tree_util.tree_map(np.asarray, results)
  timing["eval_s"] = time.perf_counter() - t0
  summary = summarise(results)
  text = table(summary, cfg)
  if cfg.grid_inner_lr:
    t0 = time.perf_counter()
    summary["grid"] = grid_search(cfg, env, net, k_grid, houses, val_houses)
    timing["grid_s"] = time.perf_counter() - t0
    text += "\n" + grid_table(summary["grid"])
  (job.out / "table.md").write_text(text)
  print(text)
  plots.maml_adaptation(results, om.SCENARIOS, job.out / "adaptation.png", "objnav text-MAML: greedy success")
  plots.maml_training(curves, job.out / "meta_training.png", "episodic A2C (no_adapt's agent)")
  np.savez_compressed(
    job.out / "curves.npz",
    **{k: v for k, v in curves.items()},
    **{f"{s}.{m}.{f}": results[s][m][f] for s in om.SCENARIOS for m in METHODS for f in FIELDS},
  )
  (job.out / "checkpoints").mkdir(exist_ok=True)
  checkpoint.save(
    job.out / "checkpoints" / "maml.npz",
    jax.tree_util.tree_map(np.asarray, state.params),
    {"task": "objnav", "meta": "maml", "seed": job.run.seed, "config": dataclasses.asdict(cfg)},
  )
  episodes = cfg.maml.seeds * cfg.maml.iterations * cfg.maml.episodes_per_update
  summary["run"] = {
    "seeds": cfg.maml.seeds,
    "meta_training_episodes_per_seed": cfg.maml.iterations * cfg.maml.episodes_per_update,
    "episodes_per_s": round(episodes / max(timing["train_wall_s"], 1e-9), 1),
    **{k: round(v, 2) for k, v in timing.items()},
  }
  return summary, ["table.md", "adaptation.png", "meta_training.png", "curves.npz", "checkpoints/maml.npz"]


MAML = Task(MetaConfig, validate_meta, run_maml, agents=("plain",), resumable=True, checkpoints=checkpoints)
