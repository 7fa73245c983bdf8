"""Metres from a position to a task's nearest success viewpoint along the house's roadmap (SPL's anchor)."""

import jax
import jax.numpy as jnp

from jaxnav.layout import make_grid
from jaxnav.spec import SceneSpec


def cell_of(spec: SceneSpec, xy: jax.Array) -> jax.Array:
  """(...) int32 grid cell holding the positions xy (..., 2)."""
  rows, cols = spec.grid
  col = jnp.clip(jnp.floor(xy[..., 0] / spec.cell_size), 0, cols - 1).astype(jnp.int32)
  row = jnp.clip(jnp.floor(xy[..., 1] / spec.cell_size), 0, rows - 1).astype(jnp.int32)
  return row * cols + col


def success_distance(spec: SceneSpec, params, xy: jax.Array) -> jax.Array:
  """() metres from the position xy (2,) to the nearest success viewpoint of one task: a point of the room holding
  an instance of the target within the sensor's visible distance of it (ObjectNav's viewpoints, Batra et al. 2020).
  The way there follows the roadmap (to xy's room centre, through doors) into that room and then runs straight;
  heading and occlusion are ignored, as turns cost no metres in SPL. The anchor of SPL and Soft-SPL."""
  layout, grid = params.layout, make_grid(spec)
  reach = spec.sensor["visible_distance"] + spec.target_half_size  # from the object's centre
  here = cell_of(spec, xy)
  to_node = jnp.linalg.norm(xy - jnp.asarray(grid.cell_center, jnp.float32)[here]) + layout.node_dist[here]  # (N,)
  n_c, n_e = grid.num_cells, grid.num_edges
  doors = jnp.asarray(grid.edge_mid, jnp.float32)  # (E, 2)
  room = cell_of(spec, layout.target_pos)  # (T,)
  sides = jnp.asarray(grid.edge_cells)  # (E, 2)
  enters = layout.door[None] & ((sides[None, :, 0] == room[:, None]) | (sides[None, :, 1] == room[:, None]))  # (T, E)

  def beyond(points):  # (P, 2) -> (T, P) metres from each point to each instance's viewpoints, straight
    return jnp.maximum(jnp.linalg.norm(points[None] - layout.target_pos[:, None], axis=-1) - reach, 0.0)

  through = jnp.where(enters, to_node[None, n_c : n_c + n_e] + beyond(doors), jnp.inf).min(-1)  # (T,)
  inside = jnp.where(room == here, beyond(xy[None])[:, 0], jnp.inf)  # (T,) already in that room
  mine = layout.target_class == params.target
  return jnp.min(jnp.where(mine, jnp.minimum(inside, through), jnp.inf))
