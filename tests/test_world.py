"""MJX against MuJoCo C on the exported MJCF: ray scans and physics, with named tolerances."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import world
from jaxnav.mujoco_c import MujocoScene, velocity_command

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
  return jax.jit(lambda params, pose: world.ray_scan(env.world, params.geoms, pose))


def test_exported_mjcf_matches_mjx_scene(env, scenes):
  params, scene = scenes[0]
  mjx_scene = world.with_geoms(env.world.scene, params.geoms)
  assert scene.model.ngeom == env.world.scene.ngeom
  np.testing.assert_allclose(scene.model.geom_pos, np.asarray(mjx_scene.geom_pos), atol=1e-6)
  np.testing.assert_allclose(scene.model.geom_size, np.asarray(mjx_scene.geom_size), atol=1e-6)
  phys = env.world.physics
  for name in ("opt.timestep", "body_mass", "actuator_gainprm", "dof_armature"):
    obj_c, obj_j = scene.model, phys
    for part in name.split("."):
      obj_c, obj_j = getattr(obj_c, part), getattr(obj_j, part)
    np.testing.assert_allclose(np.asarray(obj_c)[-1:] if name == "body_mass" else obj_c,
                               np.asarray(obj_j)[-1:] if name == "body_mass" else obj_j, rtol=1e-6)


def test_ray_scan_matches_mujoco_c(env, scenes, mjx_scan):
  rng = np.random.default_rng(0)
  hits = 0
  for params, scene in scenes:
    # Poses: the spawn, a dozen roadmap nodes (room centres, doors, approach poses), random headings.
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


@pytest.mark.parametrize("house", [0, 1, 2])
def test_physics_matches_mujoco_c(env, scenes, house):
  """100 physics steps (20 env steps) under the same go-to-pose goals; the robot is driven into walls on purpose."""
  params, scene = scenes[house]
  spawn = np.asarray(params.layout.spawn)
  data = world.reset_data(env.world, jnp.asarray(spawn))
  scene.reset(spawn.astype(np.float64))
  drive = jax.jit(lambda d, g: world.drive(env.world, params.geoms, d, g))
  max_err, contacts = 0.0, 0
  for k in range(20):
    q = scene.data.qpos.copy()
    heading = 0.0 if k < 10 else math.pi / 2  # push east, then north: far beyond the room's walls
    goal = np.array([q[0] + 3 * math.cos(heading), q[1] + 3 * math.sin(heading), q[2] + 0.4])
    data = drive(data, jnp.asarray(goal, jnp.float32))
    for _ in range(env.spec.physics["substeps"]):
      scene.data.ctrl[:] = velocity_command(scene.data.qpos.tolist(), goal, env.spec.robot)
      world.mujoco.mj_step(scene.model, scene.data)
      contacts += scene.data.ncon
    max_err = max(max_err, np.abs(np.asarray(data.qpos) - scene.data.qpos).max())
  assert contacts > 0, "the trajectory never touched anything"
  assert max_err < PHYSICS_TOL


def test_contact_proxies_cover_every_reachable_obstacle(spec, layouts):
  """Over 1,024 houses and 64 free poses each, no more obstacles lie within reach than there are proxies."""
  reach = world.contact_reach(spec)
  geoms = jax.jit(jax.vmap(lambda l: world.layout_geoms(spec, l)))(layouts)
  pos, size = np.asarray(geoms.pos), np.asarray(geoms.size)
  solid = world.solid_mask(spec)[None] & (pos[..., 2] > 0)
  nodes = world.make_grid(spec).node_pos
  rng = np.random.default_rng(0)
  worst = 0
  for i in range(pos.shape[0]):
    free = nodes[layouts.node_mask[i]]
    pts = free[rng.integers(0, len(free), 64)] + rng.uniform(-0.3, 0.3, (64, 2))
    gap = np.linalg.norm(np.maximum(np.abs(pts[:, None] - pos[i, None, :, :2]) - size[i, None, :, :2], 0), axis=-1)
    worst = max(worst, ((gap < reach) & solid[i][None]).sum(1).max())
  assert 2 <= worst <= spec.physics["contact_proxies"]


def test_controller_reaches_goal(env, scenes):
  params, _ = scenes[2]
  spawn = jnp.asarray(params.layout.spawn)
  data = world.reset_data(env.world, spawn)
  goal = spawn + jnp.array([0.2, -0.1, 0.5])  # inside the free square around the room centre
  drive = jax.jit(lambda d: world.drive(env.world, params.geoms, d, goal))
  for _ in range(4):
    data = drive(data)
  np.testing.assert_allclose(np.asarray(data.qpos), np.asarray(goal), atol=0.02)


def test_batched_model_in_axes(env):
  """The explicit brax-style form: batched layout fields plus an in_axes pytree for jax.vmap."""
  params = jax.jit(jax.vmap(env.sample_params))(jax.random.split(jax.random.key(3), 4))
  batched, in_axes = world.batched_model(env.world.scene, params.geoms)
  assert batched.geom_pos.shape == (4,) + env.world.scene.geom_pos.shape
  assert in_axes.geom_size == 0 and in_axes.body_mass is None
  first = jax.vmap(lambda m: m.geom_pos[1:-1], in_axes=(in_axes,))(batched)
  np.testing.assert_array_equal(np.asarray(first), np.asarray(params.geoms.pos))
