"""MJX against MuJoCo C on the exported MJCF: ray scans and physics, with named tolerances."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import world
from jaxnav.mujoco_c import MujocoScene

RAY_DEPTH_TOL = 1e-4   # metres; float32 MJX against float64 C at identical poses
PHYSICS_TOL = 1e-3     # metres / radians after 100 physics steps, contacts included


@pytest.fixture(scope="module")
def scenes(env):
  """Three houses as (params, MuJoCo C scene built from the exported MJCF)."""
  params = jax.jit(jax.vmap(env.sample_params))(jax.random.split(jax.random.key(11), 3))
  host = jax.tree_util.tree_map(np.asarray, params)
  out = []
  for i in range(3):
    p = jax.tree_util.tree_map(lambda x: x[i], params)
    h = jax.tree_util.tree_map(lambda x: x[i], host)
    out.append((p, MujocoScene(env.spec, world.to_mjcf(env.spec, h.geoms, h.layout.spawn), h.geoms.cls)))
  return out


@pytest.fixture(scope="module")
def mjx_scan(env):
  def scan(params, pose):
    model = env.model(params)
    data = world.reset_data(env.world, model, pose)
    return world.ray_scan(env.world, model, data, params.geoms.cls)
  return jax.jit(scan)


def test_exported_mjcf_matches_mjx_model(env, scenes):
  params, scene = scenes[0]
  mjx_model = env.model(params)
  assert scene.model.ngeom == env.world.model.ngeom
  np.testing.assert_allclose(scene.model.geom_pos, np.asarray(mjx_model.geom_pos), atol=1e-6)
  np.testing.assert_allclose(scene.model.geom_size, np.asarray(mjx_model.geom_size), atol=1e-6)


def test_ray_scan_matches_mujoco_c(env, scenes, mjx_scan):
  rng = np.random.default_rng(0)
  hits = 0
  for params, scene in scenes:
    # Poses: the spawn, each approach pose, each room centre, with random headings.
    layout = jax.tree_util.tree_map(np.asarray, params.layout)
    nodes = np.asarray(world.make_grid(env.spec).node_pos)[layout.node_mask]
    xy = np.concatenate([layout.spawn[None, :2], nodes[:: max(1, len(nodes) // 12)]])
    for p in xy:
      pose = np.array([p[0], p[1], rng.uniform(-math.pi, math.pi)], np.float32)
      depth, cls = map(np.asarray, mjx_scan(params, jnp.asarray(pose)))
      scene.reset(pose.astype(np.float64))
      c_depth, c_cls = scene.scan()
      np.testing.assert_array_equal(cls, c_cls)
      np.testing.assert_allclose(depth, c_depth, atol=RAY_DEPTH_TOL)
      hits += (cls > 0).sum()
  assert hits > 500  # the scans really hit walls, furniture and objects


def test_physics_matches_mujoco_c(env, scenes):
  """100 physics steps (20 env steps) of identical controls; the robot is driven into a wall on purpose."""
  params, scene = scenes[1]
  model = env.model(params)
  spawn = np.asarray(params.layout.spawn)
  data = world.reset_data(env.world, model, jnp.asarray(spawn))
  scene.reset(spawn.astype(np.float64))
  step = jax.jit(lambda d, u: jax.lax.fori_loop(0, 5, lambda _, d: world.mjx.step(model, d.replace(ctrl=u)), d))
  max_err, contacts = 0.0, 0
  for k in range(20):
    u = np.array([1.5, 0.3, 0.5 if k % 4 else -0.8])  # a steady push towards +x: it meets a wall within 20 steps
    data = step(data, jnp.asarray(u, jnp.float32))
    for _ in range(5):
      scene.data.ctrl[:] = u
      world.mujoco.mj_step(scene.model, scene.data)
      contacts += scene.data.ncon
    max_err = max(max_err, np.abs(np.asarray(data.qpos) - scene.data.qpos).max())
  assert contacts > 0, "the trajectory never touched anything"
  assert max_err < PHYSICS_TOL


def test_controller_reaches_goal(env, scenes):
  params, _ = scenes[2]
  model = env.model(params)
  spawn = jnp.asarray(params.layout.spawn)
  data = world.reset_data(env.world, model, spawn)
  goal = spawn + jnp.array([0.2, -0.1, 0.5])  # inside the free square around the room centre
  drive = jax.jit(lambda d: world.drive(env.world, model, d, goal))
  for _ in range(4):
    data = drive(data)
  np.testing.assert_allclose(np.asarray(data.qpos), np.asarray(goal), atol=0.02)
