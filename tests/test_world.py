"""MJX against MuJoCo C on the exported MJCF: ray scans and physics, with named tolerances."""

import dataclasses
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import world
from jaxnav.envs.objnav import DONE
from jaxnav.mujoco_c import MujocoObjectNav, MujocoScene, velocity_command
from jaxnav.spec import DEFAULT_SPEC_PATH, SpecError

RAY_DEPTH_TOL = 1e-4  # metres; float32 MJX against float64 C at identical poses
PHYSICS_TOL = 1e-3  # metres / radians after 100 physics steps, contacts included
EPISODE_DEPTH_TOL = 1e-3  # metres, over a 500-physics-step episode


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
  return jax.jit(lambda params, pose: world.ray_scan(env.spec, params.geoms, pose))


def test_exported_mjcf_matches_the_layout_and_the_physics_model(env, scenes):
  """The exported scene holds the layout's boxes (floor first, robot last) and MJX's physics parameters."""
  params, scene = scenes[0]
  g = params.geoms
  assert scene.model.ngeom == g.pos.shape[0] + 2
  np.testing.assert_allclose(scene.model.geom_pos[1:-1], np.asarray(g.pos), atol=1e-6)
  np.testing.assert_allclose(scene.model.geom_size[1:-1], np.asarray(g.size), atol=1e-6)
  phys = env.world.physics
  for name in ("opt.timestep", "body_mass", "actuator_gainprm", "dof_armature"):
    obj_c, obj_j = scene.model, phys
    for part in name.split("."):
      obj_c, obj_j = getattr(obj_c, part), getattr(obj_j, part)
    np.testing.assert_allclose(
      np.asarray(obj_c)[-1:] if name == "body_mass" else obj_c,
      np.asarray(obj_j)[-1:] if name == "body_mass" else obj_j,
      rtol=1e-6,
    )


def test_ray_scan_matches_mujoco_c(env, scenes, mjx_scan):
  rng = np.random.default_rng(0)
  hits = inside = 0
  for params, scene in scenes:
    layout = jax.tree_util.tree_map(np.asarray, params.layout)
    # Poses: the spawn, a dozen roadmap nodes (room centres, doors, approach poses), and inside each target
    # object (not solid: the robot may stand on one, and both casters then report its exit face).
    nodes = np.asarray(world.make_grid(env.spec).node_pos)[layout.node_mask]
    xy = np.concatenate(
      [layout.spawn[None, :2], nodes[:: max(1, len(nodes) // 12)], layout.target_pos[layout.target_class >= 0]]
    )
    for p in xy:
      pose = np.array([p[0], p[1], rng.uniform(-math.pi, math.pi)], np.float32)
      depth, cls = map(np.asarray, mjx_scan(params, jnp.asarray(pose)))
      scene.reset(pose.astype(np.float64))
      c_depth, c_cls = np.zeros(len(depth)), np.zeros(len(depth), np.int32)
      scene.scan(c_depth, c_cls)
      np.testing.assert_array_equal(cls, c_cls)
      np.testing.assert_allclose(depth, c_depth, atol=RAY_DEPTH_TOL)
      hits += (cls > 0).sum()
      inside += (cls >= 2 + env.spec.num_furniture).all()  # every ray sees the target it starts in
  assert hits > 500 and inside >= 3  # the scans really hit walls, furniture and objects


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


def test_contact_bound_is_what_the_default_spec_carries(spec):
  """4 wall pieces and the 4 corner slots around an interior grid vertex: 8, and the default carries 8."""
  assert world.contact_bound(spec) == 8 == spec.physics["contact_proxies"]


def test_too_few_proxies_are_refused(spec, tmp_path):
  few = dataclasses.replace(spec, physics={**spec.physics, "contact_proxies": 6})
  with pytest.raises(SpecError, match=r"physics.contact_proxies: 6 cannot carry .* at least 8"):
    world.make_world(few)
  path = tmp_path / "few.toml"
  path.write_text(DEFAULT_SPEC_PATH.read_text().replace("contact_proxies = 8", "contact_proxies = 6"))
  out = subprocess.run([sys.executable, "-m", "jaxnav.scenes", "check", str(path)], capture_output=True, text=True)
  assert out.returncode == 2 and out.stderr.count("\n") == 1 and "contact_proxies: 6" in out.stderr


def _tight_spots(spec, layout) -> np.ndarray:
  """(P, 2) robot positions at the tight spots of one house: every room corner at every grid vertex (touching
  both walls, and a little off them), and both sides of every door frame."""
  grid = world.make_grid(spec)
  rows, cols = spec.grid
  off = spec.wall_thickness / 2 + spec.robot["radius"] + np.array([0.005, 0.15])
  vx, vy = np.meshgrid(np.arange(cols + 1) * spec.cell_size, np.arange(rows + 1) * spec.cell_size)
  vertex = np.stack([vx.ravel(), vy.ravel()], -1)
  quadrant = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]])
  corners = (vertex[:, None, None] + quadrant[None, :, None] * off[None, None, :, None]).reshape(-1, 2)
  doors = []
  for mid, vertical in zip(grid.edge_mid[layout.door], grid.edge_vertical[layout.door]):
    for across in (-0.25, 0.0, 0.25):
      for along in (-0.3, 0.3):  # beside each frame, in the doorway and either side of the wall
        d = np.array([across, along]) if vertical else np.array([along, across])
        doors.append(mid + d)
  return np.concatenate([corners, np.reshape(doors, (-1, 2))])


def test_contact_proxies_hold_at_corners_and_door_frames(env, spec, layouts):
  """At every tight spot of 64 houses, with_contact_proxies itself is called: every wall or piece of furniture
  within reach of the robot is among its proxies (corners are where most obstacles crowd in)."""
  reach, k = world.contact_reach(spec), spec.physics["contact_proxies"]
  proxies = jax.jit(
    jax.vmap(lambda g, xy: world.with_contact_proxies(spec, env.world.physics, g, xy).geom_pos[:k], in_axes=(None, 0))
  )
  geoms = jax.jit(jax.vmap(lambda l: world.layout_geoms(spec, l)))(jax.tree_util.tree_map(lambda x: x[:64], layouts))
  geoms = jax.tree_util.tree_map(np.asarray, geoms)
  solid = world.solid_mask(spec)
  crowd, checked = 0, 0
  for i in range(64):
    layout = jax.tree_util.tree_map(lambda x: x[i], layouts)
    g = jax.tree_util.tree_map(lambda x: x[i], geoms)
    on = solid & (g.pos[:, 2] > 0)
    xy = _tight_spots(spec, layout)
    gap = world._box_gap(xy, g.pos[on, :2], g.size[on, :2])
    xy = xy[gap.min(1) >= spec.robot["radius"] - 1e-6]  # where the robot can stand
    gap = world._box_gap(xy, g.pos[on, :2], g.size[on, :2])
    got = np.asarray(proxies(g, jnp.asarray(xy, jnp.float32)))  # (P, k, 3)
    for p in range(len(xy)):
      need = g.pos[on][gap[p] < reach]
      assert all(np.isclose(got[p], n, atol=1e-6).all(-1).any() for n in need), f"house {i}, robot at {xy[p]}"
      crowd, checked = max(crowd, len(need)), checked + 1
  assert checked > 64 * 20 and 7 <= crowd <= k


def test_controller_reaches_goal(env, scenes):
  params, _ = scenes[2]
  spawn = jnp.asarray(params.layout.spawn)
  data = world.reset_data(env.world, spawn)
  goal = spawn + jnp.array([0.2, -0.1, 0.5])  # inside the free square around the room centre
  drive = jax.jit(lambda d: world.drive(env.world, params.geoms, d, goal))
  for _ in range(4):
    data = drive(data)
  np.testing.assert_allclose(np.asarray(data.qpos), np.asarray(goal), atol=0.02)


@pytest.fixture(scope="module")
def episode(env):
  """jit(params, actions (T,)) -> first observation and per step (obs, reward, done, truncated) of ObjectNav."""

  def run(params, actions):
    obs, state = env.reset(jax.random.key(0), params)

    def body(state, a):
      obs, state, reward, done, info = env.step(jax.random.key(0), state, a, params)
      return state, (obs, reward, done, info["truncated"])

    return obs, jax.lax.scan(body, state, actions)[1]

  return jax.jit(run)


@pytest.mark.parametrize("house", [0, 1, 2])
def test_mujoco_c_twin_matches_objectnav_over_an_episode(env, scenes, episode, house):
  """The C peer the env bench races computes what ObjectNav computes: a whole 100-step episode (random moves
  and turns, Done at the end) gives the same observations, rewards and terminations."""
  params, _ = scenes[house]
  h = jax.tree_util.tree_map(np.asarray, params)
  twin = MujocoObjectNav(
    env.spec,
    world.to_mjcf(env.spec, h.geoms, h.layout.spawn),
    h.geoms.cls,
    h.layout.spawn,
    h.layout.room_type,
    int(h.target),
  )
  actions = np.random.default_rng(house).integers(0, DONE, env.spec.actions["max_steps"])
  actions[-1] = DONE
  first, (obs, reward, done, truncated) = jax.tree_util.tree_map(np.asarray, episode(params, jnp.asarray(actions)))
  c_obs, _ = twin.reset()
  steps = [(c_obs, None)] + [(o, (r, te, tr)) for o, r, te, tr, _ in (twin.step(a) for a in actions)]
  for t, (c_obs, c_out) in enumerate(steps):
    o = first if t == 0 else jax.tree_util.tree_map(lambda x: x[t - 1], obs)
    np.testing.assert_allclose(o["depth"], c_obs["depth"], atol=EPISODE_DEPTH_TOL, err_msg=f"step {t}")
    for key in ("classes", "views", "room", "target"):
      np.testing.assert_array_equal(o[key], c_obs[key], err_msg=f"{key}, step {t}")
    if c_out is not None:
      c_reward, c_terminated, c_truncated = c_out
      assert reward[t - 1] == pytest.approx(c_reward, abs=1e-6)
      assert (done[t - 1] & ~truncated[t - 1], truncated[t - 1]) == (c_terminated, c_truncated), f"step {t}"
  assert done[-1] and not done[:-1].any()
