"""Embodied RoomNav (BRM, Wu et al. 2019): reach a room of the target type in a generated MJX house."""

import jax
import jax.numpy as jnp

from jaxnav import layout as layout_lib
from jaxnav import world as world_lib
from jaxnav.envs.objnav import STEP_PENALTY, SUCCESS_REWARD, EnvParams, ObjectNav

ACTIONS = ("move_ahead", "turn_left", "turn_right")  # no Done: arriving in the target room ends the episode
# BRM trains its sub-policies on a reward shaped by the house's labels; ours is potential-based (Ng et al. 1999:
# it leaves the optimal policy unchanged): this much per metre of geodesic progress toward the target room.
SHAPING = 0.1


def room_distance(spec, layout: layout_lib.Layout, target, xy) -> jax.Array:
  """() metres from `xy` to the nearest room of type `target`: to a door of the robot's room, then along the
  roadmap's doors to one that opens into such a room (0 inside one, inf if the house has none)."""
  grid = layout_lib.make_grid(spec)
  rows, cols = spec.grid
  n_c = grid.num_cells
  ea, eb = jnp.asarray(grid.edge_cells[:, 0]), jnp.asarray(grid.edge_cells[:, 1])
  is_target = layout.room_type == target  # (C,)
  entry = layout.door & (is_target[ea] | is_target[eb])  # (E,) doors into a target room
  door_dist = layout.node_dist[n_c : n_c + grid.num_edges, n_c : n_c + grid.num_edges]  # (E, E) door to door
  to_entry = jnp.min(jnp.where(entry[None, :], door_dist, jnp.inf), -1)  # (E,)
  col = jnp.clip(jnp.floor(xy[0] / spec.cell_size), 0, cols - 1).astype(jnp.int32)
  row = jnp.clip(jnp.floor(xy[1] / spec.cell_size), 0, rows - 1).astype(jnp.int32)
  cell = row * cols + col
  mine = layout.door & ((ea == cell) | (eb == cell))  # (E,) doors out of this room
  via = jnp.linalg.norm(jnp.asarray(grid.edge_mid, jnp.float32) - xy, axis=-1) + to_entry
  return jnp.where(is_target[cell], 0.0, jnp.min(jnp.where(mine, via, jnp.inf)))


class RoomNav(ObjectNav):
  """RoomNav in the objnav houses: `params.target` is a room type (an index into spec.room_names) other than the
  spawn room's; the episode succeeds, and ends, when the robot stands in a room of that type. The observation
  is ObjectNav's (scan, views, BRM's room bits, target); the reward −0.01 a step, +5 on arrival, plus SHAPING per
  metre of progress."""

  def __init__(self, spec=None, rules=None, generator=None):
    super().__init__(spec, rules, generator)
    self.num_actions = len(ACTIONS)
    self.target_names = self.spec.room_names

  def sample_params(self, key: jax.Array, allowed: jax.Array | None = None) -> EnvParams:
    """A fresh house and a target room type in it other than the spawn room's, among the `allowed` types ((K,)
    bool; None: all), drawn uniformly over the types present; a house without one is drawn again."""
    k_first, k_redraw, k_target = jax.random.split(key, 3)
    K = self.spec.num_rooms
    allowed = jnp.ones(K, bool) if allowed is None else jnp.asarray(allowed, bool)

    def candidates(layout):
      present = jax.nn.one_hot(layout.room_type, K, dtype=bool).any(0)  # (-1: an unused cell, no type)
      return present & allowed & (jnp.arange(K) != layout.room_type[layout.spawn_cell])

    layout = self.draw_house(k_first, k_redraw, candidates)
    target = layout_lib.categorical(k_target, candidates(layout).astype(jnp.float32)).astype(jnp.int32)
    return EnvParams(layout=layout, geoms=world_lib.layout_geoms(self.spec, layout), target=target)

  def _transition(self, params: EnvParams, state, action):
    spec, a = self.spec, self.spec.actions
    pose = state.data.qpos[:3]
    data = self._drive(params, state, action)  # RoomNav's actions are ObjectNav's first three
    t = state.t + 1
    success = world_lib.room_bits(spec, params.layout, data.qpos[:2])[params.target]
    before = room_distance(spec, params.layout, params.target, pose[:2])
    after = room_distance(spec, params.layout, params.target, data.qpos[:2])
    progress = jnp.where(jnp.isfinite(before) & jnp.isfinite(after), before - after, 0.0)
    reward = STEP_PENALTY + SHAPING * progress + jnp.where(success, SUCCESS_REWARD, 0.0)
    done = success | (t >= a["max_steps"])
    info = {"success": success, "truncated": done & ~success, "pose": data.qpos[:3], "steps": t}
    return data, state.replace(t=t), reward, done, info

  def observe(self, data, params: EnvParams):
    """ObjectNav's observation; the second value is whether the robot stands in a room of the target type."""
    obs, _ = super().observe(data, params)
    return obs, obs["room"][params.target]
