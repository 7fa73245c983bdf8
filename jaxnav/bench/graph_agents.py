"""`python -m jaxnav.bench graph-agents`: what a graph prior costs in training, and distil-adapt's GTN layer vs PyTorch.

1. Training env steps/s of every agent (jaxnav's A2C or PPO trainer, the recipe's LSTM network) in interleaved rounds
   of jitted chunks on the same envs, each relative to `plain` (no graph): `overhead_<agent>`.
2. The GTN layer (meta-path adjacencies, the per-channel GCN, one output per node) forward + backward on one
   training batch (envs × rollout samples): jaxnav's `nn.graph.gtn` under jit vs a PyTorch GTN written as the
   reference implementation writes it, with every core's threads (`ratio_gtn_torch`).
"""

import dataclasses
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import devices as devices_lib
from jaxnav.algos.on_policy import Learning
from jaxnav.bench.timing import interleaved_rates, median_ratio
from jaxnav.nn import graph
from jaxnav.nn.actor_critic import AGENTS, GTN_CHANNELS, GTN_LAYERS, GTN_WIDTH, TARGET_INPUTS, Network, canonical_agent
from jaxnav.priors import Priors
from jaxnav.spec import SceneSpec, SpecError, load_spec
from jaxnav.tasks.objnav.config import ObjNavConfig
from jaxnav.tasks.objnav.trainer import make_trainer, state_sharding, training_tasks


def bench_config(
  envs: int, rollout: int, pool: int, seeds: int, algo: str = "ppo", target: str = "match"
) -> ObjNavConfig:
  """The recipe's training (`algo`, the default LSTM network with the recipe's target input) on a smaller pool."""
  cfg = ObjNavConfig()
  return dataclasses.replace(
    cfg,
    algo=(algo,),
    seeds=seeds,
    envs=envs,
    rollout=rollout,
    learning=Learning(),
    network=dataclasses.replace(Network(), target=target),
    priors=Priors(),
    scenes=dataclasses.replace(cfg.scenes, pool=pool),
  )


def training_call(cfg: ObjNavConfig, spec: SceneSpec, agent: str, updates: int, d: int):
  """(call running `updates` updates of every seed from the same state, compile s, the training Tasks)."""
  cfg = dataclasses.replace(cfg, learning=dataclasses.replace(cfg.learning, shuffle_blocks=d))  # each device's own
  trainer = make_trainer(cfg, spec, cfg.algo[0], agent=agent)
  tasks = jax.jit(lambda: training_tasks(trainer, cfg))()
  state = jax.jit(trainer.init)(jax.random.key(0), tasks)
  pinned = {}
  sharding = state_sharding(d, jax.eval_shape(lambda: state))
  if sharding is not None:
    whole = devices_lib.replicated(sharding.env, tasks)
    pinned = {"in_shardings": (sharding, whole), "out_shardings": (sharding, None)}
    state, tasks = jax.device_put((state, tasks), (sharding, whole))
  t0 = time.perf_counter()
  chunk = jax.jit(lambda s, t: trainer.run(s, updates, t), **pinned).lower(state, tasks).compile()
  compile_s = time.perf_counter() - t0
  jax.block_until_ready(chunk(state, tasks))
  return (lambda: jax.block_until_ready(chunk(state, tasks))), compile_s, tasks


def gtn_inputs(adj: np.ndarray, samples: int, class_dim: int, seed: int = 0):
  """(the layer, its params, adj (K, N, N), scores (S, N), words (N, e), output cotangent (S, C·N)): scores as
  sparse as a scan's (about a tenth of the objects seen, each at its nearness); channel weights drawn at random
  so the softmax is not uniform."""
  n = adj.shape[-1]
  k = jax.random.split(jax.random.key(seed), 6)
  layer = graph.gtn(GTN_CHANNELS, GTN_LAYERS, GTN_WIDTH)
  params = layer.init(k[0], adj.shape[0], class_dim)
  params["meta"] = [
    {"w": jax.random.normal(kk, p["w"].shape)} for kk, p in zip(jax.random.split(k[1], 9), params["meta"])
  ]
  seen = jax.random.uniform(k[2], (samples, n)) < 0.1
  scores = jnp.where(seen, jax.random.uniform(k[3], (samples, n)), 0.0)
  words = jax.random.normal(k[4], (n, class_dim))
  cotangent = jax.random.normal(k[5], (samples, GTN_CHANNELS * n))
  return layer, params, jnp.asarray(adj), scores, words, cotangent


def jax_gtn_step(layer, params, adj, scores, words, cotangent):
  """jit(params -> (out, grads of Σ out · cotangent)): the layer's forward and backward."""

  def loss(p):
    out = layer.apply(p, adj, scores, words)
    return jnp.sum(out * cotangent), out

  return jax.jit(lambda p: jax.grad(loss, has_aux=True)(p)[::-1])


def torch_gtn_step(layer_params, adj, scores, words, cotangent, threads: int):
  """(call: one forward + backward of the PyTorch GTN, the model, its inputs as tensors)."""
  import torch

  from jaxnav.bench import torch_gtn

  torch.set_num_threads(threads)
  model = torch_gtn.GTN(np.asarray(adj), words.shape[1], GTN_CHANNELS, GTN_LAYERS, GTN_WIDTH)
  torch_gtn.load_jax_params(model, layer_params)
  s, w, c = (torch.from_numpy(np.asarray(x)) for x in (scores, words, cotangent))

  def step():
    model.zero_grad(set_to_none=True)
    out = model(s, w)
    (out * c).sum().backward()
    return out

  return step, model


def run(args) -> dict:
  spec = load_spec(args.spec)
  b, t, n, d, rounds = args.batch, args.rollout, args.updates, args.devices, args.rounds
  agents = [canonical_agent(a) for a in args.agents]
  unknown = [a for a in agents if a not in AGENTS]
  if unknown or "plain" not in agents:
    raise SpecError(
      f"--agents must name plain and known agents (unknown: {', '.join(unknown) or 'none'}; choose from "
      f"{', '.join(AGENTS)})"
    )
  if args.algo not in ("a2c", "ppo") or args.target not in TARGET_INPUTS:
    raise SpecError(f"--algo must be a2c or ppo and --target one of {', '.join(TARGET_INPUTS)}")
  cfg = bench_config(b, t, args.pool, args.seeds, args.algo, args.target)
  m = cfg.learning.minibatches if args.algo == "ppo" else 1
  if b % (d * m):  # PPO's minibatches split each device's envs
    raise SpecError(f"--batch {b} does not split into {m} minibatch(es) on each of {d} device(s)")

  # ---------------- 1. training throughput per agent, interleaved rounds
  calls, compiled, tasks = {}, {}, None
  for agent in agents:
    calls[agent], compiled[agent], tasks = training_call(cfg, spec, agent, n, d)
  work = args.seeds * n * b * t
  rates = interleaved_rates([(a, calls[a], work) for a in agents], rounds)
  med = {a: statistics.median(r) for a, r in rates.items()}

  # ---------------- 2. the GTN layer, forward + backward on one training batch
  samples = b * t
  layer, params, adj, scores, words, cotangent = gtn_inputs(
    np.asarray(tasks.prior.rooms), samples, cfg.network.class_dim
  )
  ours = jax_gtn_step(layer, params, adj, scores, words, cotangent)
  t0 = time.perf_counter()
  jax.block_until_ready(ours(params))
  gtn_compile_s = time.perf_counter() - t0
  timed = [("jaxnav", lambda: jax.block_until_ready(ours(params)), samples)]
  result_torch = {}
  try:
    import torch  # noqa: F401 - the bench extra

    step, _ = torch_gtn_step(params, adj, scores, words, cotangent, os.cpu_count() or 1)
    step()
    timed.append(("torch", step, samples))
  except ImportError:
    result_torch = {"torch": "not installed (pip install torch): no ratio_gtn_torch"}
  gtn_rates = interleaved_rates(timed, max(rounds, args.gtn_repeats))
  out = {
    "benchmark": "graph-agents",
    "algo": args.algo,
    "target": args.target,
    "agents": list(agents),
    "envs": b,
    "rollout": t,
    "seeds": args.seeds,
    "updates_per_chunk": n,
    "devices": d,
    "rounds": rounds,
    "steps_per_s": {a: round(m) for a, m in med.items()},
    **{f"overhead_{a}": round(median_ratio(rates[a], rates["plain"]), 3) for a in agents if a != "plain"},
    "compile_s": {a: round(c, 2) for a, c in compiled.items()},
    "gtn_samples": samples,
    "gtn_jaxnav_samples_per_s": round(statistics.median(gtn_rates["jaxnav"])),
    "gtn_jaxnav_compile_s": round(gtn_compile_s, 2),
    "rates": {a: [round(r) for r in v] for a, v in {**rates, **{f"gtn_{k}": v for k, v in gtn_rates.items()}}.items()},
    "note": "overheads: medians of each round's ratio to plain (env steps/s, the same envs and chunk); the GTN: "
    "forward + backward samples/s, medians over interleaved rounds; a shared, noisy host",
    "host": {"cpus": os.cpu_count(), "jax": jax.__version__},
  }
  if "torch" in gtn_rates:
    import torch

    out["gtn_torch_samples_per_s"] = round(statistics.median(gtn_rates["torch"]))
    out["ratio_gtn_torch"] = round(median_ratio(gtn_rates["jaxnav"], gtn_rates["torch"]), 3)
    out["host"]["torch"], out["host"]["torch_threads"] = torch.__version__, torch.get_num_threads()
  return {**out, **result_torch}
