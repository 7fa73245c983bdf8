"""`python -m jaxnav.bench env`: the batched MJX env against MuJoCo C stepping the same exported scenes."""
import os
import platform
import time

import gymnasium as gym
import jax
import mujoco
import numpy as np
from mujoco import rollout

from jaxnav import world as world_lib
from jaxnav.bench.timing import median_rate
from jaxnav.envs.objnav import MOVE, RIGHT, ObjectNav
from jaxnav.mujoco_c import MujocoObjectNav
from jaxnav.spec import load_spec
from jaxnav.wrappers.autoreset import AutoReset, random_actions
from jaxnav.wrappers.autoreset import rollout as env_rollout


def run(args) -> dict:
  """jaxnav's batched MJX env vs MuJoCo C through a gymnasium vector env, on the same exported scenes."""
  spec = load_spec(args.spec)
  env = ObjectNav(spec)
  substeps = spec.physics["substeps"]
  b, n = args.batch, args.steps
  devices = jax.devices()
  if b % len(devices):
    raise SystemExit(f"bench: --batch {b} is not divisible by the {len(devices)} devices")

  # ---------------- jaxnav: the vector env's auto-resetting step (ObjectNavVector's), vmapped, n steps per call.
  auto = AutoReset(env)
  obs, vstate, pool = jax.jit(auto.init, static_argnums=(1, 2))(jax.random.key(0), b, args.pool)
  params = vstate.params
  if len(devices) > 1:  # data parallel: the batch axis split over a 1-D device mesh
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    obs, vstate = jax.device_put((obs, vstate), shard)
  act = random_actions(RIGHT - MOVE + 1)  # moves and turns only: Done would just add resets

  def rollout_jax(obs, vstate, key):  # the vector env's step, observation kept
    return env_rollout(auto, key, obs, vstate, pool, n, act)

  run = jax.jit(rollout_jax)
  t = time.perf_counter()
  compiled = run.lower(obs, vstate, jax.random.key(2)).compile()
  compile_s = time.perf_counter() - t
  out = compiled(obs, vstate, jax.random.key(2))
  jax.block_until_ready(out)  # warm-up (timed calls restart from the same state)
  mjx_rate, mjx_rates = median_rate(lambda: jax.block_until_ready(compiled(obs, vstate, jax.random.key(3))),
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
    out = median_rate(run_c, args.c_envs * args.c_steps * substeps, args.repeats)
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
  ceiling, _ = median_rate(lambda: rollout.rollout(models, datas, state0, ctrl), nb * args.rollout_steps,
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


