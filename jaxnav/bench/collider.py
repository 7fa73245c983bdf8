"""`python -m jaxnav.bench collider`: MJX's env step with jaxnav's analytic sphere–box collider against mujoco-mjx's
general sphere–convex one, and how far each parts from MuJoCo C over whole episodes."""

import contextlib
import time
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import devices as devices_lib
from jaxnav import world as world_lib
from jaxnav.bench.timing import interleaved_rates, median_ratio
from jaxnav.envs.objnav import MOVE, RIGHT, ObjectNav
from jaxnav.mujoco_c import MujocoObjectNav, export_scene
from jaxnav.spec import load_spec
from jaxnav.wrappers.autoreset import AutoReset, random_actions, rollout

VARIANTS = ("analytic", "general")


def _traced_with(variant: str):
  """Where `world.drive` traces: as shipped (analytic), or with mujoco-mjx's own sphere–box collider."""
  if variant == "analytic":
    return contextlib.nullcontext()
  return mock.patch.object(world_lib, "analytic_sphere_box", contextlib.nullcontext)


def _episode_poses(env, params, actions):
  """(T, 3) poses after each action of one episode from the spawn."""
  _, state = env.reset(jax.random.key(0), params)

  def body(s, a):
    _, s, *_ = env.step(jax.random.key(0), s, a, params)
    return s, s.data.qpos

  return jax.lax.scan(body, state, actions)[1]


def run(args) -> dict:
  spec = load_spec(args.spec)
  b, n, d = args.batch, args.steps, args.devices
  try:
    devices_lib.check(d, b)
  except ValueError as e:
    raise SystemExit(f"bench: {e}") from None
  env = ObjectNav(spec)
  auto = AutoReset(env)
  obs, vstate, pool = jax.jit(auto.init, static_argnums=(1, 2))(jax.random.key(0), b, args.pool)
  if d > 1:
    obs, vstate = jax.device_put((obs, vstate), devices_lib.agent_sharding(d, (obs, vstate)))
  moves_and_turns = random_actions(RIGHT - MOVE + 1)

  # the same episodes for both variants and MuJoCo C: moves ahead 70 % of the time, so the robot meets walls
  k = args.episodes
  params = jax.jit(jax.vmap(env.sample_params))(jax.random.split(jax.random.key(3), k))
  rng = np.random.default_rng(1)
  steps = spec.actions["max_steps"]
  actions = np.where(rng.random((k, steps)) < 0.7, MOVE, rng.integers(MOVE + 1, RIGHT + 1, (k, steps)))
  scans, compile_s, poses = {}, {}, {}
  for v in VARIANTS:
    with _traced_with(v):
      t = time.perf_counter()
      scans[v] = (
        jax.jit(lambda o, s, key: rollout(auto, key, o, s, pool, n, moves_and_turns))
        .lower(obs, vstate, jax.random.key(2))
        .compile()
      )
      compile_s[v] = time.perf_counter() - t
      poses[v] = np.asarray(jax.jit(jax.vmap(lambda p, a: _episode_poses(env, p, a)))(params, jnp.asarray(actions)))
    jax.block_until_ready(scans[v](obs, vstate, jax.random.key(2)))  # warm-up
  if scans["analytic"].as_text() == scans["general"].as_text():
    raise RuntimeError("bench collider: both variants compiled to the same program (world.drive's swap not seen)")

  host = jax.tree_util.tree_map(np.asarray, params)
  deviation, contact_steps = {v: [] for v in VARIANTS}, []
  for i in range(k):
    twin = MujocoObjectNav(spec, *export_scene(spec, host, i))
    twin.reset()
    c_poses, touching = [], 0
    for a in actions[i].tolist():
      twin.transition(a)
      twin.observe()
      c_poses.append(twin.scene.data.qpos.copy())
      touching += twin.scene.data.ncon > 0  # contacts at the step's last substep
    contact_steps.append(touching)
    for v in VARIANTS:
      deviation[v].append(float(np.abs(poses[v][i] - np.array(c_poses)).max()))

  work = b * n * spec.physics["substeps"]
  rates = interleaved_rates(
    [(v, lambda v=v: jax.block_until_ready(scans[v](obs, vstate, jax.random.key(3))), work) for v in VARIANTS],
    args.repeats,
  )
  return {
    "benchmark": "collider",
    "analytic_steps_per_s": round(float(np.median(rates["analytic"]))),
    "general_steps_per_s": round(float(np.median(rates["general"]))),
    "speedup": round(median_ratio(rates["analytic"], rates["general"]), 3),
    "compile_s": {v: round(c, 2) for v, c in compile_s.items()},
    "c_deviation_median": {v: float(np.median(x)) for v, x in deviation.items()},
    "c_deviation_worst": {v: max(x) for v, x in deviation.items()},
    "c_deviation_per_episode": {v: [float(f"{x:.3g}") for x in xs] for v, xs in deviation.items()},
    "c_contact_steps_per_episode": contact_steps,
    "unit": "physics steps per second of the in-graph auto-resetting env (bench env's mjx_scan side); deviation: "
    "largest |MJX pose - MuJoCo C pose| (m or rad) over each whole episode",
    "sides": {
      "analytic": "jaxnav.collision.sphere_box, C's closest-point form (what world.drive traces with)",
      "general": "mujoco-mjx 3.17's sphere_convex (the box as a mesh)",
    },
    "batch": b,
    "devices": d,
    "episodes": k,
    "repeats": args.repeats,
    "rates": {v: [round(r) for r in x] for v, x in rates.items()},
    "statistic": "median over interleaved rounds; speedup: median of the rounds' ratios",
  }
