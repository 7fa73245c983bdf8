"""`python -m jaxnav.bench maml`: keys-task MAML's meta-update vmapped vs a Python loop over tasks, and the
vmapped (N, α, β) grid search vs its points one after another."""

import dataclasses
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim
from jaxnav.algos import maml, text_maml
from jaxnav.algos.text_maml import Settings
from jaxnav.bench.timing import median_rate
from jaxnav.spec import load_spec
from jaxnav.tasks.keys import maml as km
from jaxnav.tasks.keys.config import MamlConfig


def run(args) -> dict:
  """Keys-task MAML: time per meta-update, vmapped over the meta-batch vs a Python loop over its tasks (each task's
  meta-gradient jitted, summed, one Adam step), for several meta-batch sizes; then text-MAML's (N, α, β) grid search
  as one vmapped program vs the same grid points one after another."""
  spec = load_spec(args.spec)
  tmap = jax.tree_util.tree_map
  cfg = MamlConfig(maml=Settings(trajectories=args.trajectories))
  k_houses, k_init, k_tasks, k_grid = jax.random.split(jax.random.key(args.seed), 4)
  houses, can_host = jax.jit(partial(km.sample_houses, cfg, spec))(k_houses)
  sample = partial(km.sample_episodes, cfg, spec, houses, can_host)
  seen, unseen = text_maml.seen_models(cfg.maml), km.unseen_targets(spec, cfg)
  weights = text_maml.task_weights(can_host, seen, ~unseen)
  loss = partial(km.reinforce_loss, cfg, spec, km.target_vectors(spec, cfg))
  opt = optim.adam(cfg.maml.outer_lr)
  meta, state = text_maml.meta_init(km.init(spec, k_init), cfg.maml.inner_lr, opt)

  def draw(key, n, weights):
    """A meta-batch of n tasks drawn by `weights`: (inner (n, 1, K) and outer (n, K)) loss batches."""
    return text_maml.meta_batch(cfg.maml, sample, weights, key, n)[1:]

  batches = jax.jit(draw, static_argnums=1)

  update = jax.jit(maml.make_meta_update(loss, opt))
  task_grad = jax.jit(
    jax.grad(lambda mp, tr, va: maml.task_loss(loss, {**mp, "lr": jax.lax.stop_gradient(mp["lr"])}, tr, va)[0])
  )
  add = jax.jit(lambda a, b: tmap(jnp.add, a, b))
  step = jax.jit(lambda g, s, mp, n: opt.update(tmap(lambda x: x / n, g), s, mp))

  def loop_update(per_task):
    grads = None
    for tr, va in per_task:
      g = task_grad(meta, tr, va)
      grads = g if grads is None else add(grads, g)
    return step(grads, state, meta, len(per_task))

  rows = []
  for n in args.meta_batches:
    inner, outer = batches(jax.random.fold_in(k_tasks, n), n, weights)
    per_task = [(tmap(lambda x: x[i], inner), tmap(lambda x: x[i], outer)) for i in range(n)]
    t = time.perf_counter()
    jax.block_until_ready(update(meta, state, inner, outer))
    compile_s = time.perf_counter() - t
    jax.block_until_ready(loop_update(per_task))  # compiles the per-task pieces
    vmapped, v_rates = median_rate(lambda: jax.block_until_ready(update(meta, state, inner, outer)), 1, args.repeats)
    loop, l_rates = median_rate(lambda: jax.block_until_ready(loop_update(per_task)), 1, args.repeats)
    rows.append(
      {
        "meta_batch": n,
        "vmapped_ms": round(1e3 / vmapped, 2),
        "loop_ms": round(1e3 / loop, 2),
        "speedup": round(vmapped / loop, 2),
        "vmapped_compile_s": round(compile_s, 2),
        "episodes": n * cfg.maml.trajectories * 2,
        "vmapped_ms_all": [round(1e3 / r, 2) for r in v_rates],
        "loop_ms_all": [round(1e3 / r, 2) for r in l_rates],
      }
    )
    print(f"meta-batch {n}: vmapped {1e3 / vmapped:.1f} ms, loop {1e3 / loop:.1f} ms per meta-update", flush=True)

  # ---------------- (N, α, β) grid search: meta-train each (α, β) with snapshots at every N, score each snapshot
  g_cfg = dataclasses.replace(cfg, maml=dataclasses.replace(cfg.maml, meta_batch=args.grid_meta_batch))
  k_val, k_run = jax.random.split(k_grid)
  val_inner, val_outer = batches(k_val, args.grid_val_tasks, text_maml.task_weights(can_host, ~seen, ~unseen))

  def grid_point(alpha, beta):
    """(len(N),) validation success after one inner step, of the meta-parameters after each N outer updates."""
    opt_g = optim.adam(beta)
    meta_g, state_g = text_maml.meta_init(km.init(spec, k_init), alpha, opt_g)
    scores, done = [], 0
    for i, n in enumerate(args.grid_n):
      meta_g, state_g, _ = text_maml.meta_train(
        g_cfg.maml, loss, sample, opt_g, weights, meta_g, state_g, jax.random.fold_in(k_run, i), n - done
      )
      done = n
      _, metrics = maml.meta_loss(loss, meta_g, val_inner, val_outer)
      scores.append(metrics["outer"]["success"].mean())
    return jnp.stack(scores)

  alphas, betas = (
    jnp.asarray(x, jnp.float32).ravel() for x in jnp.meshgrid(jnp.asarray(args.grid_alpha), jnp.asarray(args.grid_beta))
  )
  vmapped_grid = jax.jit(jax.vmap(grid_point))
  one_point = jax.jit(grid_point)
  t = time.perf_counter()
  vmapped_grid = vmapped_grid.lower(alphas, betas).compile()
  one_point = one_point.lower(alphas[0], betas[0]).compile()
  grid_compile_s = time.perf_counter() - t
  t = time.perf_counter()
  scores = np.asarray(jax.block_until_ready(vmapped_grid(alphas, betas)))  # (points, len(N))
  grid_vmapped_s = time.perf_counter() - t
  t = time.perf_counter()
  sequential = np.stack([np.asarray(jax.block_until_ready(one_point(a, b))) for a, b in zip(alphas, betas)])
  grid_sequential_s = time.perf_counter() - t
  best = np.unravel_index(np.argmax(scores), scores.shape)
  print(
    f"grid of {scores.size} points: vmapped {grid_vmapped_s:.1f} s, one after another {grid_sequential_s:.1f} s",
    flush=True,
  )
  return {
    "benchmark": "maml",
    "trajectories": cfg.maml.trajectories,
    "inner_steps": cfg.maml.inner_steps,
    "second_order": True,
    "repeats": args.repeats,
    "meta_update": rows,
    "grid": {
      "alpha": list(args.grid_alpha),
      "beta": list(args.grid_beta),
      "n": list(args.grid_n),
      "meta_batch": args.grid_meta_batch,
      "validation_tasks": args.grid_val_tasks,
      "points": int(scores.size),
      "vmapped_s": round(grid_vmapped_s, 2),
      "sequential_s": round(grid_sequential_s, 2),
      "speedup": round(grid_sequential_s / grid_vmapped_s, 2),
      "compile_s": round(grid_compile_s, 2),
      "validation_success": scores.astype(float).round(3).tolist(),
      "max_abs_difference_vmapped_vs_sequential": round(float(np.abs(scores - sequential).max()), 4),
      "best": {
        "n": args.grid_n[best[1]],
        "alpha": round(float(alphas[best[0]]), 6),
        "beta": round(float(betas[best[0]]), 6),
        "validation_success": round(float(scores[best]), 3),
      },
    },
  }
