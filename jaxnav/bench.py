"""Benchmarks, each a ratio measured side by side in one run: `python -m jaxnav.bench {env,keys,maml,maml-sinusoid,
devices}`."""
import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

from jaxnav.cli import ArgumentParser


def _median_rate(fn, work: float, repeats: int) -> tuple[float, list[float]]:
  """Runs fn() `repeats` times; returns the median of work/seconds and every rate (machines here are noisy)."""
  rates = []
  for _ in range(repeats):
    t = time.perf_counter()
    fn()
    rates.append(work / (time.perf_counter() - t))
  return statistics.median(rates), rates


def _numbers(kind):
  def parse(text: str) -> tuple:
    try:
      return tuple(kind(x) for x in text.split(",") if x.strip())
    except ValueError:
      raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of {kind.__name__}s") from None
  parse.__name__ = f"{kind.__name__} list"
  return parse


_ints, _floats = _numbers(int), _numbers(float)


def bench_env(args) -> dict:
  """jaxnav's batched MJX env vs MuJoCo C through a gymnasium vector env, on the same exported scenes."""
  import jax
  import gymnasium as gym
  import mujoco
  import numpy as np
  from mujoco import rollout

  from jaxnav import world as world_lib
  from jaxnav.envs.objnav import MOVE, RIGHT, ObjectNav
  from jaxnav.mujoco_c import MujocoObjectNav
  from jaxnav.spec import load_spec

  spec = load_spec(args.spec)
  env = ObjectNav(spec)
  substeps = spec.physics["substeps"]
  b, n = args.batch, args.steps
  devices = jax.devices()
  if b % len(devices):
    raise SystemExit(f"bench: --batch {b} is not divisible by the {len(devices)} devices")

  # ---------------- jaxnav: the vector env's auto-resetting step (ObjectNavVector's), vmapped, scanned n steps per call.
  _, vstate, pool = jax.jit(env.init_batch, static_argnums=(1, 2))(jax.random.key(0), b, args.pool)
  params = vstate.params
  if len(devices) > 1:  # data parallel: the batch axis split over a 1-D device mesh
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    vstate = jax.device_put(vstate, shard)

  def rollout_jax(vstate, key):  # moves and turns only: Done would just add resets
    return env.random_rollout(key, vstate, pool, n, RIGHT - MOVE + 1)

  run = jax.jit(rollout_jax)
  t = time.perf_counter()
  compiled = run.lower(vstate, jax.random.key(2)).compile()
  compile_s = time.perf_counter() - t
  out = compiled(vstate, jax.random.key(2))
  jax.block_until_ready(out)  # warm-up (timed calls restart from the same state)
  mjx_rate, mjx_rates = _median_rate(lambda: jax.block_until_ready(compiled(vstate, jax.random.key(3))),
                                     b * n * substeps, args.repeats)

  # ---------------- MuJoCo C: the same scenes exported, through gymnasium's SyncVectorEnv.
  host = jax.tree_util.tree_map(np.asarray, params)
  def scene(i):
    xml = world_lib.to_mjcf(spec, jax.tree_util.tree_map(lambda x: x[i], host.geoms), host.layout.spawn[i])
    return xml, host.geoms.cls[i], host.layout.spawn[i], host.layout.room_type[i], int(host.target[i])
  scenes = [scene(i) for i in range(args.c_envs)]
  rng = np.random.default_rng(0)
  actions = rng.integers(0, 3, (args.c_steps, args.c_envs))
  makers = [lambda s=s: MujocoObjectNav(spec, *s) for s in scenes]

  def race(vec) -> tuple[float, list[float]]:
    vec.reset(seed=0)
    def run_c():
      for a in actions:
        vec.step(a)
    run_c()  # warm-up
    out = _median_rate(run_c, args.c_envs * args.c_steps * substeps, args.repeats)
    vec.close()
    return out

  same_step = gym.vector.AutoresetMode.SAME_STEP
  c_rate, c_rates = race(gym.vector.SyncVectorEnv(makers, autoreset_mode=same_step))
  # The same envs, one worker process each (gymnasium's AsyncVectorEnv), so both cores step MuJoCo.
  async_rate, _ = race(gym.vector.AsyncVectorEnv(makers, autoreset_mode=same_step, context="fork"))

  # ---------------- ceiling: MuJoCo C physics only, multi-threaded rollout, no observation, no Python per step.
  models = [mujoco.MjModel.from_xml_string(s[0]) for s in scenes]
  nb = args.c_envs * 4
  models = [models[i % len(models)] for i in range(nb)]
  nthread = os.cpu_count() or 1
  datas = [mujoco.MjData(models[0]) for _ in range(nthread)]
  state0 = np.zeros((nb, mujoco.mj_stateSize(models[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)))
  for i, m in enumerate(models):
    d = mujoco.MjData(m)
    d.qpos[:] = scenes[i % len(scenes)][2]
    mujoco.mj_getState(m, d, state0[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
  ctrl = rng.uniform(-1, 1, (nb, args.rollout_steps, models[0].nu))
  rollout.rollout(models, datas, state0, ctrl)  # warm-up
  ceiling, _ = _median_rate(lambda: rollout.rollout(models, datas, state0, ctrl), nb * args.rollout_steps,
                            args.repeats)

  return {
      "benchmark": "env",
      "mjx_steps_per_s": round(mjx_rate), "mujoco_c_steps_per_s": round(c_rate), "ratio": round(mjx_rate / c_rate, 3),
      "compile_s": round(compile_s, 2), "batch": b, "devices": len(devices),
      "mujoco_c_async_steps_per_s": round(async_rate), "ratio_async": round(mjx_rate / async_rate, 3),
      "async_processes": args.c_envs,
      "mujoco_c_rollout_steps_per_s": round(ceiling), "rollout_threads": nthread,
      "unit": "physics steps per second (each env step = %d physics steps + one %d-ray semantic scan)"
              % (substeps, spec.sensor["rays"]),
      "repeats": args.repeats, "statistic": "median",
      "mjx_rates": [round(r) for r in mjx_rates], "mujoco_c_rates": [round(r) for r in c_rates],
      "mujoco_c_envs": args.c_envs, "geoms": int(env.world.scene.ngeom),
      "contact_proxies": spec.physics["contact_proxies"],
      "versions": {"jax": jax.__version__, "mujoco": mujoco.__version__, "python": platform.python_version()},
      "machine": f"{platform.machine()}, {os.cpu_count()} cores",
  }


def main(argv=None):
  parser = ArgumentParser(prog="python -m jaxnav.bench", description=__doc__)
  sub = parser.add_subparsers(dest="which", required=True)
  p = sub.add_parser("env", help="batched MJX env vs MuJoCo C through gymnasium (physics + semantic observation)")
  p.add_argument("--batch", type=int, default=512, help="environments in the jitted batch")
  p.add_argument("--steps", type=int, default=40, help="env steps per timed call")
  p.add_argument("--pool", type=int, default=512, help="houses in the auto-reset pool (at least --batch)")
  p.add_argument("--c-envs", type=int, default=16, help="MuJoCo C environments in the gymnasium vector env")
  p.add_argument("--c-steps", type=int, default=100, help="vector-env steps per timed MuJoCo C run")
  p.add_argument("--rollout-steps", type=int, default=500, help="physics steps per mujoco.rollout trajectory")
  p.add_argument("--repeats", type=int, default=5, help="timed repetitions; the median is reported")
  p.add_argument("--devices", type=int, default=1, help="host CPU devices to shard the batch over")
  p.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  p.add_argument("--json", action="store_true", help="print one JSON object")
  p.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  k = sub.add_parser("keys", help="keys-study training (200 GCN agents, REINFORCE) vs PyTorch loop and torch.func")
  k.add_argument("--models", type=int, default=20, help="placement models")
  k.add_argument("--inits", type=int, default=10, help="initialisations per model")
  k.add_argument("--episodes", type=int, default=200, help="jaxnav: episodes per agent per timed call")
  k.add_argument("--maps", type=int, default=32, help="pre-sampled maps per placement model")
  k.add_argument("--torch-loop-episodes", type=int, default=3, help="PyTorch loop: episodes per agent per timed run")
  k.add_argument("--torch-vmap-episodes", type=int, default=20, help="torch.func: episodes per agent per timed run")
  k.add_argument("--repeats", type=int, default=5, help="timed repetitions; the median is reported")
  k.add_argument("--devices", type=int, default=1, help="host CPU devices to shard the agents over")
  k.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  k.add_argument("--json", action="store_true", help="print one JSON object")
  k.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  m = sub.add_parser("maml-sinusoid", help="Finn et al.'s 10-shot sinusoid regression: MAML vs a pre-trained MLP")
  m.add_argument("--iterations", type=int, default=70000, help="outer steps (MAML) and pre-training steps")
  m.add_argument("--eval-tasks", type=int, default=600, help="test tasks")
  m.add_argument("--seed", type=int, default=0, help="random seed")
  m.add_argument("--json", action="store_true", help="print one JSON object")
  m.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  q = sub.add_parser("maml", help="keys-task MAML: meta-update time vmapped vs a loop over tasks; vmapped grid search")
  q.add_argument("--meta-batches", type=_ints, default=(1, 8, 32, 128), help="meta-batch sizes, comma-separated")
  q.add_argument("--trajectories", type=int, default=10, help="K episodes per inner step and outer loss")
  q.add_argument("--grid-alpha", type=_floats, default=(0.25, 0.5, 1.0), help="inner step sizes of the grid")
  q.add_argument("--grid-beta", type=_floats, default=(5e-4, 1e-3), help="outer Adam rates of the grid")
  q.add_argument("--grid-n", type=_ints, default=(25, 50, 100), help="outer-update counts N of the grid (increasing)")
  q.add_argument("--grid-meta-batch", type=int, default=4, help="tasks per outer update in the grid search")
  q.add_argument("--grid-val-tasks", type=int, default=8, help="validation tasks (unseen models) scoring the grid")
  q.add_argument("--repeats", type=int, default=5, help="timed repetitions; the median is reported")
  q.add_argument("--seed", type=int, default=0, help="random seed")
  q.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  q.add_argument("--json", action="store_true", help="print one JSON object")
  q.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  d = sub.add_parser("devices", help="keys-study training chunks on 1 vs N host devices (agents sharded)")
  d.add_argument("--devices", type=int, default=2, help="N: the sharded run's host devices")
  d.add_argument("--models", type=int, default=20, help="placement models")
  d.add_argument("--inits", type=int, default=10, help="initialisations per model")
  d.add_argument("--chunk", type=int, default=25, help="updates per timed jitted chunk (jaxnav.train's --log-every)")
  d.add_argument("--repeats", type=int, default=3, help="timed chunks per worker")
  d.add_argument("--rounds", type=int, default=3, help="alternating 1-device / N-device worker rounds")
  d.add_argument("--worker", type=int, default=0, help=argparse.SUPPRESS)  # internal: one device count's process
  d.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  d.add_argument("--json", action="store_true", help="print one JSON object")
  d.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  args = parser.parse_args(argv)
  for name in ("batch", "steps", "pool", "c_envs", "c_steps", "rollout_steps", "repeats", "devices", "models",
               "inits", "episodes", "maps", "torch_loop_episodes", "torch_vmap_episodes", "iterations", "eval_tasks",
               "trajectories", "grid_meta_batch", "grid_val_tasks", "chunk", "rounds"):
    if getattr(args, name, 1) < 1:
      parser.exit(2, f"bench: --{name.replace('_', '-')} must be at least 1\n")
  if getattr(args, "devices", 1) > 1 and args.which != "devices":  # before jax initialises its backend
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={args.devices}")
  from jaxnav.spec import SpecError
  try:
    if args.which == "keys":
      from jaxnav.bench_keys import bench_keys
      result = bench_keys(args)
    elif args.which == "maml":
      if list(args.grid_n) != sorted(set(args.grid_n)) or min(args.meta_batches + args.grid_n) < 1:
        parser.exit(2, "bench: --grid-n must be increasing positive counts and --meta-batches positive\n")
      from jaxnav.bench_maml import bench_maml
      result = bench_maml(args)
    elif args.which == "devices":
      from jaxnav import bench_devices
      if args.devices < 2 or (args.models * args.inits) % args.devices:
        parser.exit(2, f"bench: devices compares 1 with --devices N >= 2 that divides the {args.models * args.inits}"
                       " agents\n")
      result = bench_devices.worker(args) if args.worker else bench_devices.bench_devices(args)
    elif args.which == "maml-sinusoid":
      from jaxnav.bench_maml import bench_sinusoid
      result = bench_sinusoid(args)
    else:
      result = bench_env(args)
  except SpecError as e:
    parser.exit(2, f"bench: {e}\n")
  result["command"] = "python -m jaxnav.bench " + " ".join(argv if argv is not None else sys.argv[1:])
  if args.out:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    suffix = f"_{args.devices}dev" if getattr(args, "devices", 1) > 1 and args.which != "devices" else ""
    (out / f"{args.which.replace('-', '_')}{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
  print(json.dumps(result) if args.json else json.dumps(result, indent=2))


if __name__ == "__main__":
  main()
