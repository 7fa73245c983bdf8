"""`python -m jaxnav.bench env`: the batched MJX env against MuJoCo C stepping the same exported scenes."""

import os
import platform
import time

import gymnasium as gym
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout

from jaxnav import devices as devices_lib
from jaxnav import world as world_lib
from jaxnav.bench.mujoco_batch import BatchObjectNav
from jaxnav.bench.timing import interleaved_rates, median_rate, median_ratio
from jaxnav.bench.workers import Workers, pin
from jaxnav.envs.objnav import MOVE, RIGHT
from jaxnav.mujoco_c import MujocoObjectNav, batch_observation, export_scene, lean_envs, lean_rollout
from jaxnav.spec import load_spec
from jaxnav.wrappers.autoreset import AutoReset, VecState, random_actions, task_params
from jaxnav.wrappers.autoreset import rollout as env_rollout
from jaxnav.wrappers.gym import ObjectNavVector

MOVES_AND_TURNS = RIGHT - MOVE + 1  # random actions among these: Done would only add resets


def _lean_setup(spec, scenes, actions, core):
  """One process of the plain-C peer: its share of the scenes, stepped by `lean_rollout` on each order."""
  pin(core)
  obs = batch_observation(spec, len(scenes))
  envs = lean_envs(spec, scenes, obs)
  for env in envs:
    env.restart()
  reward, done = np.zeros(len(envs)), np.zeros(len(envs), bool)
  lean_rollout(envs, actions[:2], reward, done)  # warm-up
  return lambda order: lean_rollout(envs, actions, reward, done)


def _batch_setup(spec, scenes, actions, nthread):
  """The MuJoCo 4 peer's process: `BatchObjectNav` over every scene, stepped through `actions` (T, n) per order."""
  batch = BatchObjectNav(spec, scenes, nthread=nthread)

  def run(order):
    for a in actions:
      batch.step(a)

  run(None)  # warm-up
  return run


def batch_rows(auto: AutoReset, pool, sizes, work: int, repeats: int) -> list:
  """[{batch, steps, physics_steps_per_s, compile_s}]: the jitted scan of auto-resetting steps on one device of the
  default backend at each batch size of `sizes`, episodes started in the pool's tasks in turn, each call about
  `work` env steps (at least one step per env): how one device's env scales with the batch. One device: sharded
  over 2 host devices the 65,536-env program hung in jaxlib's batched LAPACK calls (every thread waiting)."""
  size = jax.tree_util.tree_leaves(pool.params)[0].shape[0]
  device = jax.devices()[0]
  rows = []
  for b in sizes:
    steps = max(1, work // b)
    task = jnp.arange(b, dtype=jnp.int32) % size
    obs, state = jax.tree_util.tree_map(lambda x: x[task], (pool.obs, pool.state))
    obs, vstate = jax.device_put((obs, VecState(state=state, task=task)), device)
    t = time.perf_counter()
    scan = jax.jit(
      lambda obs, vstate, key, n=steps: env_rollout(auto, key, obs, vstate, pool, n, random_actions(MOVES_AND_TURNS))
    )
    scan = scan.lower(obs, vstate, jax.random.key(2)).compile()
    compile_s = time.perf_counter() - t
    call = lambda: jax.block_until_ready(scan(obs, vstate, jax.random.key(3)))  # noqa: E731
    call()  # warm-up
    rate, _ = median_rate(call, b * steps * auto.env.spec.physics["substeps"], repeats)
    rows.append({"batch": b, "steps": steps, "physics_steps_per_s": round(rate), "compile_s": round(compile_s, 2)})
    print(f"[env] batch {b:,}: {rate:,.0f} physics steps/s ({steps} steps per call)", flush=True)
  return rows


def run(args) -> dict:
  """jaxnav's batched MJX env vs MuJoCo C (gymnasium's SyncVectorEnv, a lean loop with one process per core, and
  MuJoCo 4's batch stepper) on the same exported scenes, all timed in interleaved rounds."""
  spec = load_spec(args.spec)
  substeps = spec.physics["substeps"]
  b, n, d = args.batch, args.steps, args.devices
  try:
    devices_lib.check(d, b)
  except ValueError as e:
    raise SystemExit(f"bench: {e}") from None
  rng = np.random.default_rng(0)

  # ---------------- jaxnav as `gym.make_vec` users get it: ObjectNavVector.step from Python, observations to numpy.
  vec = ObjectNavVector(b, spec, pool_size=args.pool, devices=d)
  vec.reset(seed=0)
  actions = rng.integers(0, MOVES_AND_TURNS, (n, b))

  def run_vec():
    for a in actions:
      vec.step(a)

  t = time.perf_counter()
  vec.step(actions[0])  # compiles
  first_step_s = time.perf_counter() - t
  t = time.perf_counter()
  run_vec()  # warm-up
  compile_s = first_step_s - (time.perf_counter() - t) / n  # the first step's time beyond a steady step's

  # ---------------- jaxnav inside a jitted program (what a training loop runs): n steps scanned, no host copies.
  auto = AutoReset(vec.env)
  obs, vstate, pool = jax.jit(auto.init, static_argnums=(1, 2))(jax.random.key(0), b, args.pool)
  if d > 1:
    obs, vstate = jax.device_put((obs, vstate), devices_lib.agent_sharding(d, (obs, vstate)))
  scan = jax.jit(lambda obs, vstate, key: env_rollout(auto, key, obs, vstate, pool, n, random_actions(MOVES_AND_TURNS)))
  t = time.perf_counter()
  scan = scan.lower(obs, vstate, jax.random.key(2)).compile()
  scan_compile_s = time.perf_counter() - t
  jax.block_until_ready(scan(obs, vstate, jax.random.key(2)))  # warm-up (timed calls restart from the same state)

  # ---------------- MuJoCo C: the same scenes exported.
  host = jax.tree_util.tree_map(np.asarray, task_params(pool, vstate.task))
  scenes = [export_scene(spec, host, i) for i in range(args.c_envs)]
  c_actions = rng.integers(0, MOVES_AND_TURNS, (args.c_steps, args.c_envs))
  sync = gym.vector.SyncVectorEnv(
    [lambda s=s: MujocoObjectNav(spec, *s) for s in scenes], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
  )
  sync.reset(seed=0)

  def run_sync():
    for a in c_actions:
      sync.step(a)

  run_sync()  # warm-up
  shares = [list(range(k, len(scenes), args.c_processes)) for k in range(args.c_processes)]
  lean = Workers(
    _lean_setup, [(spec, [scenes[i] for i in mine], c_actions[:, mine], k) for k, mine in enumerate(shares)]
  )

  # ---------------- MuJoCo 4's batch stepper: the in-graph side's b houses, one simulation each, threads = cores,
  # in a process of its own (as a user's MuJoCo program runs: no XLA threads beside it).
  nthread = os.cpu_count() or 1
  batch = Workers(_batch_setup, [(spec, [export_scene(spec, host, i) for i in range(b)], actions, nthread)])

  # ---------------- ceiling: MuJoCo C physics only, multi-threaded rollout, no observation, no Python per step.
  models = [mujoco.MjModel.from_xml_string(s[0]) for s in scenes]
  nb = args.c_envs * 4
  models = [models[i % len(models)] for i in range(nb)]
  datas = [mujoco.MjData(models[0]) for _ in range(nthread)]
  state0 = np.zeros((nb, mujoco.mj_stateSize(models[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)))
  for i, m in enumerate(models):
    data = mujoco.MjData(m)
    data.qpos[:] = scenes[i % len(scenes)][2]
    mujoco.mj_getState(m, data, state0[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
  ctrl = rng.uniform(-1, 1, (nb, args.rollout_steps, models[0].nu))
  rollout.rollout(models, datas, state0, ctrl)  # warm-up

  c_work = args.c_envs * args.c_steps * substeps
  with lean, batch:
    rates = interleaved_rates(
      [
        ("mjx", run_vec, b * n * substeps),
        ("mjx_scan", lambda: jax.block_until_ready(scan(obs, vstate, jax.random.key(3))), b * n * substeps),
        ("c_sync", run_sync, c_work),
        ("c_best", lambda: lean.run(True), c_work),
        ("c_batch", lambda: batch.run(True), b * n * substeps),
        ("c_rollout", lambda: rollout.rollout(models, datas, state0, ctrl), nb * args.rollout_steps),
      ],
      args.repeats,
    )
  sync.close()
  rows = batch_rows(auto, pool, args.batch_rows, b * n, args.repeats) if args.batch_rows else []
  med = {k: float(np.median(v)) for k, v in rates.items()}
  return {
    "benchmark": "env",
    "mjx_steps_per_s": round(med["mjx"]),
    "mujoco_c_steps_per_s": round(med["c_sync"]),
    "mujoco_c_best_steps_per_s": round(med["c_best"]),
    "ratio": round(median_ratio(rates["mjx"], rates["c_sync"]), 3),
    "ratio_best": round(median_ratio(rates["mjx"], rates["c_best"]), 3),
    "compile_s": round(compile_s, 2),
    "batch": b,
    "devices": d,
    "mjx_scan_steps_per_s": round(med["mjx_scan"]),
    "ratio_best_scan": round(median_ratio(rates["mjx_scan"], rates["c_best"]), 3),
    "scan_compile_s": round(scan_compile_s, 2),
    "mujoco_c_best_processes": args.c_processes,
    "mujoco_batch_steps_per_s": round(med["c_batch"]),
    "ratio_batch": round(median_ratio(rates["mjx"], rates["c_batch"]), 3),
    "ratio_batch_scan": round(median_ratio(rates["mjx_scan"], rates["c_batch"]), 3),
    "mujoco_batch_threads": nthread,
    "mujoco_c_rollout_steps_per_s": round(med["c_rollout"]),
    "rollout_threads": nthread,
    "unit": "physics steps per second (each env step = %d physics steps + one %d-ray semantic scan)"
    % (substeps, spec.sensor["rays"]),
    "sides": {
      "mjx": "ObjectNavVector.step from Python (gym.make_vec's env), observations copied to numpy",
      "mjx_scan": "the same auto-resetting step scanned inside one jitted program (a training loop's)",
      "c_sync": "MujocoObjectNav in gymnasium's SyncVectorEnv, one process",
      "c_best": "the same envs in a plain loop (mujoco_c.lean_rollout), one process per core",
      "c_batch": "mujoco.batch.Batch over the same b houses (one model per simulation) on one thread per core, "
      "controller and observation vectorised in numpy, the scan by Batch.ray (bench/mujoco_batch.py)",
      "c_rollout": "mujoco.rollout, physics only, no observation",
    },
    "batch_rows": rows,
    "repeats": args.repeats,
    "statistic": "median over interleaved rounds; ratios: median of the rounds' ratios; batch_rows: median of "
    "repeats, after the rounds",
    "rates": {k: [round(r) for r in v] for k, v in rates.items()},
    "mujoco_c_envs": args.c_envs,
    "obstacle_geoms": sum(world_lib.geom_counts(spec).values()),
    "contact_proxies": spec.physics["contact_proxies"],
    "versions": {"jax": jax.__version__, "mujoco": mujoco.__version__, "python": platform.python_version()},
    "machine": f"{platform.machine()}, {os.cpu_count()} cores",
  }
