"""`python -m jaxnav.bench devices`: the keys study's training chunks on 1 vs N host devices, side by side.

A process's device count is fixed when jax starts, so each count runs in its own worker process (the same
command with `--worker N`), alternately, `--rounds` times; each worker reports the median of `--repeats` timed
chunks after compiling, and the ratio is taken between the medians.
"""

import json
import os
import statistics
import subprocess
import sys
import time


def worker(args) -> dict:
  """In a process started with N host devices: compile a chunk of the study's training, time it."""
  import jax  # here, in a worker process started with its own XLA_FLAGS

  from jaxnav import devices
  from jaxnav.spec import load_spec
  from jaxnav.tasks.keys.config import KeysConfig
  from jaxnav.tasks.keys.trainer import make_trainer

  spec = load_spec(args.spec)
  cfg = KeysConfig(models=args.models, inits=args.inits, train_episodes=args.chunk * 2 * (args.repeats + 1))
  devices.check(args.worker, cfg.agents)
  trainer = make_trainer(cfg, spec)
  key = jax.random.key(0)
  sharding = devices.agent_sharding(args.worker, jax.eval_shape(trainer.init, key))
  state = jax.block_until_ready(jax.jit(trainer.init, out_shardings=sharding)(key))
  t0 = time.perf_counter()
  chunk = jax.jit(lambda s: trainer.run(s, args.chunk), in_shardings=(sharding,)).lower(state).compile()
  compile_s = time.perf_counter() - t0
  state, _ = jax.block_until_ready(chunk(state))  # warm-up
  rates = []
  for _ in range(args.repeats):
    t0 = time.perf_counter()
    state, _ = jax.block_until_ready(chunk(state))
    rates.append(cfg.agents * args.chunk * cfg.episodes_per_update / (time.perf_counter() - t0))
  return {"devices": args.worker, "compile_s": round(compile_s, 2), "episodes_per_s": rates}


def run(args) -> dict:
  return worker(args) if args.worker else compare(args)


def compare(args) -> dict:
  """Alternates 1-device and N-device workers; medians and their ratio."""
  counts = (1, args.devices)
  rates, compile_s = {n: [] for n in counts}, {n: [] for n in counts}
  for _ in range(args.rounds):
    for n in counts:
      cmd = [
        sys.executable,
        "-m",
        "jaxnav.bench",
        "devices",
        "--worker",
        str(n),
        "--models",
        str(args.models),
        "--inits",
        str(args.inits),
        "--chunk",
        str(args.chunk),
        "--repeats",
        str(args.repeats),
        "--out",
        "",
        "--json",
      ]
      if args.spec:
        cmd += ["--spec", args.spec]
      env = {"XLA_FLAGS": f"--xla_force_host_platform_device_count={n}"}
      res = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **env})
      if res.returncode:
        raise SystemExit(f"bench devices: the {n}-device worker failed: {res.stderr.strip().splitlines()[-1]}")
      out = json.loads(res.stdout.strip().splitlines()[-1])
      rates[n] += out["episodes_per_s"]
      compile_s[n].append(out["compile_s"])
  median = {n: statistics.median(r) for n, r in rates.items()}
  return {
    "benchmark": "devices",
    "agents": args.models * args.inits,
    "updates_per_chunk": args.chunk,
    "episodes_per_s": {str(n): round(m) for n, m in median.items()},
    "ratio": round(median[args.devices] / median[1], 3),
    "compile_s": {str(n): statistics.median(c) for n, c in compile_s.items()},
    "samples": {str(n): [round(r) for r in rs] for n, rs in rates.items()},
    "note": f"median of {args.rounds} alternating rounds x {args.repeats} timed chunks per device count",
  }
