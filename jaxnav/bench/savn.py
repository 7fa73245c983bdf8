"""`python -m jaxnav.bench savn`: SAVN meta-training in episodes/s — jaxnav (B episodes adapting their own
parameters in one XLA program, `jaxnav.tasks.objnav.savn`) against a PyTorch SAVN written as allenai/savn writes it
(one episode at a time through gymnasium, `create_graph=True`, the same network) and against the same PyTorch code
vectorised with torch.func over a batch of episodes, both over the MuJoCo C twin of the same houses, one
single-threaded process per core; interleaved rounds, medians of the per-round ratios (`ratio_loop`,
`ratio_vmap`). The peers compute what jaxnav computes: tests/test_savn_peer.py."""

import dataclasses
import os
import statistics
import time
from functools import partial

import jax
import numpy as np

from jaxnav import mujoco_c
from jaxnav.bench.timing import interleaved_rates, median_ratio
from jaxnav.bench.workers import Workers, pin
from jaxnav.spec import SpecError, load_spec
from jaxnav.tasks.objnav import savn
from jaxnav.tasks.objnav.config import SavnConfig
from jaxnav.tasks.objnav.savn_run import adaptation
from jaxnav.tasks.objnav.trainer import episodic_tasks, make_env, make_net


def bench_config(batch: int, horizon: int, pool: int) -> SavnConfig:
  """SAVN's defaults (the plain network adapting 4x every 6 steps) on a smaller pool."""
  cfg = SavnConfig()
  return dataclasses.replace(
    cfg,
    agent=("savn",),
    envs=batch,
    scenes=dataclasses.replace(cfg.scenes, pool=pool, train_horizon=horizon),
    priors=dataclasses.replace(cfg.priors, prior_houses=pool),
  )


def _torch_trainer(kind: str, spec, cfg: SavnConfig, k: int, *scenes):
  """Worker k's torch_savn trainer `kind` (LoopTrainer, or VmapTrainer given the scenes), pinned to core k, one
  torch thread."""
  pin(k)
  import torch

  torch.set_num_threads(1)
  from jaxnav.bench import torch_savn

  trainer = getattr(torch_savn, kind)
  return trainer(
    spec,
    *scenes,
    adaptation(cfg, True),
    cfg.learning,
    cfg.scenes.train_horizon,
    cfg.network.hidden,
    cfg.network.class_dim,
    seed=k,
  )


def _loop_setup(spec, scenes, cfg: SavnConfig, k: int):
  """Worker k of the loop peer: allenai/savn's worker, one gymnasium env per scene, cycled through."""
  trainer = _torch_trainer("LoopTrainer", spec, cfg, k)
  envs = [mujoco_c.MujocoObjectNav(spec, *s) for s in scenes]
  done = [0]

  def work(episodes: int):
    for _ in range(episodes):
      trainer.episode(envs[done[0] % len(envs)])
      done[0] += 1

  work(1)  # warm-up
  return work


def _vmap_setup(spec, scenes, cfg: SavnConfig, k: int):
  """Worker k of the torch.func peer: its share of the batch's episodes, one batched update per order."""
  trainer = _torch_trainer("VmapTrainer", spec, cfg, k, scenes)

  def work(updates: int):
    for _ in range(updates):
      trainer.update()

  work(1)  # warm-up
  return work


def run(args) -> dict:
  spec = load_spec(args.spec)
  b, n, procs, rounds = args.batch, args.updates, args.torch_processes, args.rounds
  if b % procs:
    raise SpecError(f"--batch {b} does not split evenly over --torch-processes {procs}")
  cfg = bench_config(b, args.horizon, args.pool)
  env = make_env(cfg, spec, cfg.scenes.train_horizon)
  net, a = make_net(cfg, spec, env.num_actions, "plain"), adaptation(cfg, True)
  tasks = jax.jit(lambda: episodic_tasks(env, cfg))()
  state = jax.jit(partial(savn.meta_init, cfg, net, a))(jax.random.key(0), tasks)
  t0 = time.perf_counter()
  chunk = jax.jit(lambda s, t: savn.meta_run(cfg, env, net, a, s, n, t)).lower(state, tasks).compile()
  compile_s = time.perf_counter() - t0
  jax.block_until_ready(chunk(state, tasks))
  timed = [("jaxnav", lambda: jax.block_until_ready(chunk(state, tasks)), b * n)]

  out = {
    "benchmark": "savn",
    "batch": b,
    "horizon": cfg.scenes.train_horizon,
    "adapt_every": cfg.adapt_every,
    "adaptations": cfg.adaptations,
    "second_order": not cfg.first_order,
    "hidden": cfg.network.hidden,
    "updates_per_chunk": n,
    "rounds": rounds,
    "jaxnav_compile_s": round(compile_s, 2),
  }
  try:
    import torch
  except ImportError:
    rates = interleaved_rates(timed, rounds)
    return {
      **out,
      "jaxnav_episodes_per_s": round(statistics.median(rates["jaxnav"]), 1),
      "torch": "not installed (pip install torch): no ratios",
    }
  host = jax.tree_util.tree_map(np.asarray, tasks.pool.params)
  scenes = [mujoco_c.export_scene(env.spec, host, i) for i in range(b)]
  share = [scenes[k::procs] for k in range(procs)]
  loop_eps = args.torch_loop_episodes
  with (
    Workers(_loop_setup, [(env.spec, s, cfg, k) for k, s in enumerate(share)]) as loop,
    Workers(_vmap_setup, [(env.spec, s, cfg, k) for k, s in enumerate(share)]) as batched,
  ):
    timed += [
      ("torch_loop", lambda: loop.run(loop_eps), procs * loop_eps),
      ("torch_vmap", lambda: batched.run(args.torch_vmap_updates), b * args.torch_vmap_updates),
    ]
    rates = interleaved_rates(timed, rounds)
  med = {k: statistics.median(v) for k, v in rates.items()}
  return {
    **out,
    "jaxnav_episodes_per_s": round(med["jaxnav"], 1),
    "torch_loop_episodes_per_s": round(med["torch_loop"], 1),
    "torch_vmap_episodes_per_s": round(med["torch_vmap"], 1),
    "ratio_loop": round(median_ratio(rates["jaxnav"], rates["torch_loop"]), 3),
    "ratio_vmap": round(median_ratio(rates["jaxnav"], rates["torch_vmap"]), 3),
    "torch_processes": procs,
    "rates": {k: [round(r, 2) for r in v] for k, v in rates.items()},
    "note": "meta-training episodes/s (each episode adapting 4x and backed up to θ₀ and φ); medians of "
    "interleaved rounds; the peers one single-threaded process per core; a shared, noisy host",
    "host": {"cpus": os.cpu_count(), "jax": jax.__version__, "torch": torch.__version__},
  }
