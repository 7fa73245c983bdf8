"""Guided RoomNav at the graph level, with the roadmap go-to controller as the sub-policy: no physics, so thousands of
episodes run in milliseconds (the graph level of the two levels, README's Architecture).

The controller knows only the robot's room and the rooms behind its doors: toward sub-target type u it crosses the
door into a neighbour of type u if there is one, else a door drawn at random. A crossing costs the roadmap's
centre-to-centre metres in moves (move_distance each; turns not counted). The high level decides as in the MJX
episodes (`guided`): before the first move, after N steps of a sub-task, or when it arrives.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.layout import make_grid
from jaxnav.tasks.roomnav import brm

RANDOM, PURE, BRM = 0, 1, 2  # the high levels this level runs (the indices guided.POLICIES gives them)


class Episode(NamedTuple):
  """One episode's house, reduced to its room graph (C cells), and its random draws (M crossings at most)."""

  room_type: jax.Array  # (C,) int32, −1 where no room
  door: jax.Array  # (C, C) bool
  cost: jax.Array  # (C, C) int32 moves to cross from one room's centre to a neighbour's
  spawn: jax.Array  # () int32 cell
  target: jax.Array  # () int32 room type
  draws: jax.Array  # (M,) uniform [0, 1): which random door each crossing takes


def episode_of(spec, params, key, crossings: int) -> Episode:
  """The graph-level episode of one RoomNav task (EnvParams), with `crossings` random draws from `key`."""
  layout = params.layout
  n = make_grid(spec).num_cells
  cost = jnp.ceil(layout.node_dist[:n, :n] / spec.actions["move_distance"])
  door = layout.room_adjacency(make_grid(spec))
  return Episode(
    layout.room_type,
    door,
    jnp.where(door, cost, 0).astype(jnp.int32),
    layout.spawn_cell,
    params.target,
    jax.random.uniform(key, (crossings,)),
  )


def crossing(ep: Episode, cell, sub, draw, wander):
  """The next cell: a door neighbour of type `sub` (the lowest-numbered) unless `wander`, else the door `draw`
  picks among the room's doors (uniformly)."""
  doors = ep.door[cell]
  goal = doors & (ep.room_type == sub)
  rank = jnp.cumsum(doors) - 1  # index of each door among the room's doors
  pick = jnp.argmax(doors & (rank == jnp.floor(draw * doors.sum()).astype(jnp.int32)))
  return jnp.where(goal.any() & ~wander, jnp.argmax(goal), pick)


def play(model: brm.Model, ep: Episode, policy, N, horizon: int, num_types: int):
  """One episode: (success, steps when the target room was entered (horizon + 1 if never), sub-tasks proposed)."""
  K = num_types
  types = lambda cell: jax.nn.one_hot(ep.room_type[cell], K, dtype=bool)  # noqa: E731

  def step(c, draw):
    cell, t, seg_t, sub, counts, bits, decisions, need, alive, reached = c
    decide = need & alive
    seen = brm.observe(counts, bits)
    counts = jax.tree_util.tree_map(lambda a, b: jnp.where(decide & (decisions > 0), a, b), seen, counts)
    planned, _ = brm.plan(brm.log_posterior(model, counts), types(cell), ep.target)
    sub = jnp.where(decide, jnp.where(policy == BRM, planned, ep.target), sub)
    bits = jnp.where(decide, types(cell), bits)
    seg_t = jnp.where(decide, 0, seg_t)
    decisions = decisions + decide
    nxt = crossing(ep, cell, sub, draw, policy == RANDOM)
    moved = alive & (t < horizon)
    spent = jnp.where(moved, ep.cost[cell, nxt], 0)
    cell = jnp.where(moved, nxt, cell)
    t, seg_t = t + spent, seg_t + spent
    bits = bits | (types(cell) & moved)
    success = moved & (ep.room_type[cell] == ep.target) & (t <= horizon)
    reached = jnp.where(success, t, reached)
    alive = alive & ~success & (t < horizon)
    need = (seg_t >= N) | (ep.room_type[cell] == sub)
    return (cell, t, seg_t, sub, counts, bits, decisions, need, alive, reached), None

  c0 = (
    ep.spawn,
    jnp.int32(0),
    jnp.int32(0),
    ep.target,
    brm.no_counts(K),
    types(ep.spawn),
    jnp.int32(0),
    jnp.bool_(True),
    jnp.bool_(True),
    jnp.int32(horizon + 1),
  )
  c, _ = jax.lax.scan(step, c0, ep.draws)
  return c[9] <= horizon, c[9], c[6]


def make_play(horizon: int, num_types: int):
  """play(model, episodes (E,), policy, N) -> (success (E,), steps (E,), decisions (E,)), vmapped."""
  return jax.vmap(lambda m, ep, policy, N: play(m, ep, policy, N, horizon, num_types), (None, 0, None, None))


def crossings_for(spec, horizon: int) -> int:
  """Crossings enough to spend any horizon: the cheapest crossing is half a cell on either side of a door."""
  return int(np.ceil(horizon / np.floor(spec.cell_size / spec.actions["move_distance"]))) + 1
