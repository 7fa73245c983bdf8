"""RoomNav's test episodes stratified by room distance: the doors between the spawn room and the nearest target room,
a fixed number of episodes per bin drawn in layout-seed order (the same ones for every policy and seed), and each
bin's share of all houses (to weight the bins back into an overall figure)."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.layout import make_grid
from jaxnav.tasks.roomnav import trainer as room_trainer

MAX_DRAWS = 8  # a bin is filled from at most this many times the episodes asked for, then reported short


class Stratified(NamedTuple):
  tasks: object  # EnvParams (E,), bin by bin, seed order within a bin
  doors: np.ndarray  # (E,) int: door crossings from the spawn room to the nearest target room
  which: np.ndarray  # (E,) int: each episode's bin
  share: np.ndarray  # (B,) the bins' frequencies over every house drawn (the overall figure's weights)
  drawn: int  # houses drawn to fill the bins
  seeds: np.ndarray  # (E,) each task's layout seed


def spawn_doors(spec, params) -> jax.Array:
  """() doors to cross from one task's spawn room to the nearest room of its target type (breadth-first over the
  door graph; C + 1 where none is reachable)."""
  layout, grid = params.layout, make_grid(spec)
  C = grid.num_cells
  door = layout.room_adjacency(grid)
  goal = layout.room_type == params.target  # (C,)

  def hop(i, c):
    reach, best = c
    best = jnp.where((best > C) & (reach & goal).any(), i, best)
    return reach | (door & reach[:, None]).any(0), best

  reach = jnp.arange(C) == layout.spawn_cell
  return jax.lax.fori_loop(0, C + 1, hop, (reach, jnp.int32(C + 1)))[1]


def bin_of(doors: np.ndarray, edges: list) -> np.ndarray:
  """(E,) bin index by door count: bin b holds edges[b] <= doors < edges[b + 1], the last bin everything from its
  edge up."""
  return np.clip(np.searchsorted(np.asarray(edges), doors, side="right") - 1, 0, len(edges) - 1)


def stratified(env, first: int, per_bin: int, edges: list) -> Stratified:
  """`per_bin` test tasks in every door bin, from layout seeds `first` on, in chunks of per_bin × bins houses until
  every bin is full or MAX_DRAWS chunks were drawn (a bin the houses rarely or never give stays short)."""
  B = len(edges)
  chunk = per_bin * B

  @jax.jit
  def draw(seed):
    t = room_trainer.split_tasks(env, seed, chunk)
    return t, jax.vmap(lambda p: spawn_doors(env.spec, p))(t)

  parts, doors = [], np.zeros(0, int)
  for k in range(MAX_DRAWS):
    t, d = draw(first + k * chunk)
    parts.append(t)
    doors = np.concatenate([doors, np.asarray(d)])
    count = np.bincount(bin_of(doors, edges), minlength=B)
    if count.min() >= per_bin:
      break
  which = bin_of(doors, edges)
  pick = np.concatenate([np.flatnonzero(which == b)[:per_bin] for b in range(B)])
  tasks = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x)[pick], *parts)
  return Stratified(tasks, doors[pick], which[pick], count / doors.size, doors.size, first + pick)
