"""The analytic sphere–box collider computes MJX's general sphere–convex contact (and MuJoCo C's physics keeps
agreeing: tests/test_world.py)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco.mjx._src import collision_convex, mesh
from mujoco.mjx._src.collision_types import GeomInfo

from jaxnav import collision
from jaxnav.collision import analytic_sphere_box, sphere_box_contact
from jaxnav.mjx import mjx

# a yawed box and a free sphere, the pair the robot and its proxies make
SPHERE_AND_BOX = """<mujoco><option gravity="0 0 0"/><worldbody>
  <geom type="box" size="0.5 0.3 0.4" pos="0.1 -0.2 0.4" euler="0 0 30"/>
  <body><freejoint/><geom type="sphere" size="0.2"/></body>
</worldbody></mujoco>"""


def _yaw_mat(yaw):
  c, s = np.cos(yaw), np.sin(yaw)
  return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], np.float32)


def test_sphere_box_matches_mjx_sphere_convex():
  """2,000 random spheres against random boxes (rotated about z, as a yawed proxy could be), half of them
  overlapping, some with the centre inside: every overlapping pair gives MJX's dist, contact point and normal; every
  separated pair is separated for both (MJX reports 1.0 there, beyond any margin, where this gives the gap)."""
  rng = np.random.default_rng(0)
  n = 2000
  half = rng.uniform(0.05, 1.5, (n, 3)).astype(np.float32)
  mats = np.stack([_yaw_mat(y) for y in rng.uniform(-np.pi, np.pi, n)])
  box_pos = rng.uniform(-2, 2, (n, 3)).astype(np.float32)
  radius = rng.uniform(0.1, 0.4, n).astype(np.float32)
  local = rng.uniform(-1.4, 1.4, (n, 3)) * (half + radius[:, None])  # around the box, often inside it
  sphere_pos = (box_pos + np.einsum("nij,nj->ni", mats, local)).astype(np.float32)

  # as mjx's collider calls it: the boxes made meshes batched, then the pairs mapped
  boxes = mesh.box(GeomInfo(jnp.asarray(box_pos), jnp.asarray(mats), jnp.asarray(half)))
  box_axes = jax.tree_util.tree_map(lambda _: None, boxes).replace(pos=0, mat=0, size=0, face=0, vert=0)
  eye = np.tile(np.eye(3, dtype=np.float32), (n, 1, 1))
  spheres = GeomInfo(sphere_pos, eye, np.pad(radius[:, None], ((0, 0), (0, 2))))
  theirs = jax.jit(jax.vmap(collision_convex._sphere_convex, in_axes=(0, box_axes)))(spheres, boxes)
  ours = jax.jit(jax.vmap(sphere_box_contact))(sphere_pos, radius, box_pos, mats, half)
  (dist, pos, normal), (t_dist, t_pos, t_normal) = jax.tree_util.tree_map(np.asarray, (ours, theirs))
  touching = t_dist < 0
  inside = (np.abs(local) < half).all(1)
  assert 0.3 < touching.mean() < 0.8 and inside.sum() > 50
  np.testing.assert_allclose(dist[touching], t_dist[touching], atol=1e-5)
  np.testing.assert_allclose(pos[touching], t_pos[touching], atol=1e-5)
  # unit normals: near an edge both normalise a short float32 vector (differences up to ~2e-5 seen)
  np.testing.assert_allclose(normal[touching], t_normal[touching], atol=1e-4)
  assert (dist[~touching] >= -1e-6).all()


def test_registered_collider_gives_mujoco_c_contacts():
  """mjx.forward traced with the swap gives MuJoCo C's contact (dist, point, normal) between a sphere and a box, at
  a face, an edge, a corner's reach and with the centre inside; traced without it, mjx's own."""
  model = mujoco.MjModel.from_xml_string(SPHERE_AND_BOX)
  data = mujoco.MjData(model)
  mx = mjx.put_model(model)
  with analytic_sphere_box():
    analytic = jax.jit(lambda m, d: mjx.forward(m, d))
    analytic.lower(mx, mjx.make_data(mx)).compile()  # traced here, inside the swap
  general = jax.jit(lambda m, d: mjx.forward(m, d))
  box_pos, yaw = np.array([0.1, -0.2, 0.4]), np.radians(30)
  rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
  for local in ([0.65, 0.0, 0.1], [0.62, 0.42, 0.0], [0.55, 0.33, 0.5], [0.4, 0.1, 0.0]):  # face, edge, corner, inside
    data.qpos[:3] = box_pos + rot @ np.array(local)
    data.qpos[3:] = [1, 0, 0, 0]
    mujoco.mj_forward(model, data)
    assert data.ncon == 1, local
    dx = mjx.put_data(model, data)
    for fn in (analytic, general):
      c = jax.tree_util.tree_map(np.asarray, fn(mx, dx)._impl.contact)
      assert c.dist[0] == pytest.approx(data.contact.dist[0], abs=1e-5), local
      np.testing.assert_allclose(c.pos[0], data.contact.pos[0], atol=1e-5, err_msg=str(local))
      np.testing.assert_allclose(c.frame[0, 0], data.contact.frame[0, :3], atol=1e-4, err_msg=str(local))


def test_the_swap_lasts_only_while_inside():
  """mjx's table holds its own collider again after the outermost swap ends, also when tracing raised."""
  assert collision.TABLE[collision.SPHERE_BOX] is collision.GENERAL
  with pytest.raises(ZeroDivisionError):
    with analytic_sphere_box():
      with analytic_sphere_box():
        pass
      assert collision.TABLE[collision.SPHERE_BOX] is collision.sphere_box  # the outer swap still holds
      raise ZeroDivisionError
  assert collision.TABLE[collision.SPHERE_BOX] is collision.GENERAL
