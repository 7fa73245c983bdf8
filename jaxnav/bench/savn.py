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
from jaxnav.envs.objnav import DONE
from jaxnav.spec import SpecError, load_spec
from jaxnav.tasks.objnav import savn
from jaxnav.tasks.objnav.config import SavnConfig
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


def _torch_trainer(kind: str, spec, cfg: SavnConfig, done_bias: float, k: int, *scenes):
  """Worker k's torch_savn trainer `kind` (LoopTrainer, or VmapTrainer given the scenes), pinned to core k, one
  torch thread, its Done logit's bias set as jaxnav's."""
  pin(k)
  import torch

  torch.set_num_threads(1)
  from jaxnav.bench import torch_savn

  trainer = getattr(torch_savn, kind)(
    spec,
    *scenes,
    savn.adaptation(cfg, True),
    cfg.learning,
    cfg.scenes.train_horizon,
    cfg.network.hidden,
    cfg.network.class_dim,
    seed=k,
  )
  with torch.no_grad():
    trainer.net.policy.bias[DONE] = done_bias
  return trainer


def _loop_setup(spec, scenes, cfg: SavnConfig, done_bias: float, k: int):
  """Worker k of the loop peer: allenai/savn's worker, one gymnasium env per scene, cycled through; each order
  returns the steps and episodes it played so far."""
  trainer = _torch_trainer("LoopTrainer", spec, cfg, done_bias, k)
  envs = [mujoco_c.MujocoObjectNav(spec, *s) for s in scenes]
  done = [0]

  def work(episodes: int):
    for _ in range(episodes):
      trainer.episode(envs[done[0] % len(envs)])
      done[0] += 1
    return trainer.steps, trainer.episodes

  work(1)  # warm-up
  return work


def _vmap_setup(spec, scenes, cfg: SavnConfig, done_bias: float, k: int):
  """Worker k of the torch.func peer: its share of the batch's episodes, one batched update per order."""
  trainer = _torch_trainer("VmapTrainer", spec, cfg, done_bias, k, scenes)

  def work(updates: int):
    for _ in range(updates):
      trainer.update()
    return trainer.steps, trainer.episodes

  work(1)  # warm-up
  return work


def start_state(cfg: SavnConfig, net, a, tasks, done_bias: float):
  """meta_init's state with the Done logit's bias at `done_bias` (how long the start's episodes last)."""
  state = jax.jit(partial(savn.meta_init, cfg, net, a))(jax.random.key(0), tasks)
  b = state.params["net"]["policy"]["b"].at[:, DONE].set(done_bias)
  net_params = {**state.params["net"], "policy": {**state.params["net"]["policy"], "b": b}}
  return state._replace(params={**state.params, "net": net_params})


def workload(args, spec, horizon: int, done_bias: float, torch_ok: bool) -> dict:
  """One workload (episodes of `horizon` steps from a start whose Done bias is `done_bias`): every side timed in
  interleaved rounds: rates, mean episode lengths, ratios."""
  b, n, procs, rounds = args.batch, args.updates, args.torch_processes, args.rounds
  cfg = bench_config(b, horizon, args.pool)
  env = make_env(cfg.scenes, spec, cfg.scenes.train_horizon)
  net, a = make_net(cfg.network, cfg.priors, spec, env.num_actions, "plain"), savn.adaptation(cfg, True)
  tasks = jax.jit(lambda: episodic_tasks(env, cfg))()
  state = start_state(cfg, net, a, tasks, done_bias)
  t0 = time.perf_counter()
  chunk = jax.jit(lambda s, t: savn.meta_run(cfg, env, net, a, s, n, t)).lower(state, tasks).compile()
  compile_s = time.perf_counter() - t0
  lengths = {"jaxnav": []}

  def ours():  # every round from the same start (the workload stays the same), its episodes' lengths kept
    curves = jax.block_until_ready(chunk(state, tasks)[1])
    lengths["jaxnav"].append(float(np.mean(curves["length"])))

  ours()
  timed = [("jaxnav", ours, b * n)]
  out = {"horizon": horizon, "done_bias": done_bias, "jaxnav_compile_s": round(compile_s, 2)}
  if not torch_ok:
    rates = interleaved_rates(timed, rounds)
    return {**out, "jaxnav_episodes_per_s": round(statistics.median(rates["jaxnav"]), 1)}
  host = jax.tree_util.tree_map(np.asarray, tasks.pool.params)
  scenes = [mujoco_c.export_scene(env.spec, host, i) for i in range(b)]
  share = [(env.spec, scenes[k::procs], cfg, done_bias, k) for k in range(procs)]
  loop_eps = args.torch_loop_episodes
  with Workers(_loop_setup, share) as loop, Workers(_vmap_setup, share) as batched:

    def peer(name, workers, count):
      played = [np.zeros(2)]  # steps, episodes of all workers so far

      def call():  # a round's mean episode length (the peers train on, so their episodes drift)
        total = np.sum(workers.run(count), 0)
        steps, episodes = total - played[0]
        lengths.setdefault(name, []).append(float(steps / max(episodes, 1)))
        played[0] = total

      return call

    timed += [
      ("torch_loop", peer("torch_loop", loop, loop_eps), procs * loop_eps),
      ("torch_vmap", peer("torch_vmap", batched, args.torch_vmap_updates), b * args.torch_vmap_updates),
    ]
    rates = interleaved_rates(timed, rounds)
  med = {k: statistics.median(v) for k, v in rates.items()}
  return {
    **out,
    "mean_episode_steps": {k: [round(x, 1) for x in v] for k, v in lengths.items()},  # per round
    "jaxnav_episodes_per_s": round(med["jaxnav"], 1),
    "torch_loop_episodes_per_s": round(med["torch_loop"], 1),
    "torch_vmap_episodes_per_s": round(med["torch_vmap"], 1),
    "ratio_loop": round(median_ratio(rates["jaxnav"], rates["torch_loop"]), 3),
    "ratio_vmap": round(median_ratio(rates["jaxnav"], rates["torch_vmap"]), 3),
    "rates": {k: [round(r, 2) for r in v] for k, v in rates.items()},
  }


def run(args) -> dict:
  spec = load_spec(args.spec)
  if args.batch % args.torch_processes:
    raise SpecError(f"--batch {args.batch} does not split evenly over --torch-processes {args.torch_processes}")
  cfg = bench_config(args.batch, args.horizon, args.pool)
  need = cfg.adapt_every * cfg.adaptations
  for flag, h in (("--horizon", args.horizon), ("--short-horizon", args.short_horizon or need)):
    if h < need:
      raise SpecError(f"{flag} {h} is shorter than {cfg.adaptations} adaptations every {cfg.adapt_every} steps")
  try:
    import torch
  except ImportError:
    torch = None
  study = workload(args, spec, args.horizon, args.done_bias, torch is not None)
  out = {
    "benchmark": "savn",
    "batch": args.batch,
    "adapt_every": cfg.adapt_every,
    "adaptations": cfg.adaptations,
    "second_order": not cfg.first_order,
    "hidden": cfg.network.hidden,
    "updates_per_chunk": args.updates,
    "rounds": args.rounds,
    **study,
  }
  if args.short_horizon:  # the 4-step workload of a fresh policy, the second row
    out["fresh_start"] = workload(args, spec, args.short_horizon, 0.0, torch is not None)
  if torch is None:
    return {**out, "torch": "not installed (pip install torch): no ratios"}
  return {
    **out,
    "torch_processes": args.torch_processes,
    "note": "meta-training episodes/s (each episode adapting 4x and backed up to θ₀ and φ); medians of "
    "interleaved rounds; the peers one single-threaded process per core; the study's workload: the recipe's "
    "horizon, episodes as long as its navigating start's (a Done bias on a fresh network: the same on every "
    "side); fresh_start: a fresh network's episodes (4 steps on average), the workload of the first bench",
    "host": {"cpus": os.cpu_count(), "jax": jax.__version__, "torch": torch.__version__},
  }
