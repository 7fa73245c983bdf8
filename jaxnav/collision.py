"""An analytic sphere–box collider for MJX, in place of its general sphere–convex one while `world.drive` traces.

mujoco-mjx 3.17 collides a sphere with a box through `sphere_convex`: the box built as a mesh (8 vertices, 6 faces)
for every pair, the best face by support, a projection and the nearest edge: for the robot among its 8 box proxies,
a fifth to two fifths of the env step (`python -m jaxnav.bench collider`). MuJoCo C (`mjc_SphereBox`) clamps the
sphere's centre into the box instead; this is that closest-point form, in MJX's collider convention (the normal
from the sphere into the box). The active contacts are the same; a separated pair gets its gap where mjx reports
1.0 (inactive either way at margin 0). The table it swaps an entry of is mujoco-mjx's own (pinned in
pyproject.toml); the swap lasts only while a caller traces.
"""

import contextlib
import threading

import jax.numpy as jnp

from jaxnav.mjx import mjx  # first: mujoco.mjx imported without its notes about an absent Warp

# mujoco-mjx's internals, loaded by that import (pinned in pyproject.toml)
collision_driver, collision_primitive, mjx_math = mjx._src.collision_driver, mjx._src.collision_primitive, mjx._src.math
SPHERE_BOX = (mjx.GeomType.SPHERE, mjx.GeomType.BOX)


def sphere_box_contact(sphere_pos, radius, box_pos, box_mat, half):
  """One contact of a sphere with a box: dist (negative when they overlap), pos (3,), normal (3,) from the sphere
  into the box. A centre inside the box leaves through the face it is nearest to."""
  p = box_mat.T @ (sphere_pos - box_pos)  # (3,) the centre in the box's frame
  closest = jnp.clip(p, -half, half)
  out_normal, gap = mjx_math.normalize_with_norm(closest - p)
  depth = half - jnp.abs(p)  # (3,) how far inside, per axis
  axis = jnp.arange(3) == jnp.argmin(depth)  # the nearest face's axis
  side = jnp.where(p >= 0, 1.0, -1.0)
  inside = gap < 1e-6
  normal = jnp.where(inside, jnp.where(axis, -side, 0.0), out_normal)
  closest = jnp.where(inside & axis, side * half, closest)
  dist = jnp.where(inside, -jnp.min(depth), gap) - radius
  pos = (closest + p + normal * radius) * 0.5  # midway between the two surfaces
  return dist, box_mat @ pos + box_pos, box_mat @ normal


@collision_primitive.collider(ncon=1)
def sphere_box(sphere, box):
  dist, pos, normal = sphere_box_contact(sphere.pos, sphere.size[0], box.pos, box.mat, box.size)
  return dist, pos, mjx_math.make_frame(normal)


TABLE = collision_driver._COLLISION_FUNC  # noqa: SLF001 - mujoco-mjx's collider table, read when mjx traces
GENERAL = TABLE[SPHERE_BOX]  # mujoco-mjx's own sphere–box collider (sphere_convex)
assert GENERAL.ncon == sphere_box.ncon  # one contact per pair either way: mjx sizes Data by it outside the swap
_swap = threading.RLock()  # one thread traces with the swap at a time; nested uses keep it until the outermost ends


@contextlib.contextmanager
def analytic_sphere_box():
  """While inside, mjx traces sphere–box pairs with `sphere_box` (tracing only: compiled programs keep theirs)."""
  with _swap:
    before = TABLE[SPHERE_BOX]  # GENERAL, or sphere_box inside an outer use
    TABLE[SPHERE_BOX] = sphere_box
    try:
      yield
    finally:
      TABLE[SPHERE_BOX] = before
