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


class State(NamedTuple):
  """One episode's progress at the graph level."""

  cell: jax.Array  # () int32
  t: jax.Array  # () int32 moves spent
  seg_t: jax.Array  # () int32 moves spent on the current sub-task
  sub: jax.Array  # () int32 the sub-target type
  counts: brm.Counts
  bits: jax.Array  # (K,) bool room types seen since the last decision
  decisions: jax.Array  # () int32 sub-tasks proposed
  need: jax.Array  # () bool the high level decides before the next crossing
  alive: jax.Array  # () bool
  reached: jax.Array  # () int32 moves when the target room was entered (horizon + 1 if never)


def _types(ep: Episode, cell, K: int) -> jax.Array:
  return jax.nn.one_hot(ep.room_type[cell], K, dtype=bool)


def _start(ep: Episode, horizon: int, K: int) -> State:
  zero = jnp.int32(0)
  return State(
    ep.spawn, zero, zero, ep.target, brm.no_counts(K), _types(ep, ep.spawn, K), zero, jnp.bool_(True),
    jnp.bool_(True), jnp.int32(horizon + 1),
  )  # fmt: skip


def _observe(s: State) -> tuple[jax.Array, State]:
  """Whether this episode decides before its next crossing, and its counts with the last exploration added."""
  decide = s.need & s.alive
  seen = brm.observe(s.counts, s.bits)
  counts = jax.tree_util.tree_map(lambda a, b: jnp.where(decide & (s.decisions > 0), a, b), seen, s.counts)
  return decide, s._replace(counts=counts)


def _plan(model: brm.Model, ep: Episode, s: State, K: int) -> jax.Array:
  """BRM's sub-target from the episode's room (() int32)."""
  return brm.plan(brm.log_posterior(model, s.counts), _types(ep, s.cell, K), ep.target)[0]


def _cross(ep: Episode, s: State, decide, planned, draw, policy, N, horizon: int, K: int) -> State:
  """The decision taken (`planned`: BRM's sub-target, read only where BRM decides), then one crossing."""
  sub = jnp.where(decide, jnp.where(policy == BRM, planned, ep.target), s.sub)
  bits = jnp.where(decide, _types(ep, s.cell, K), s.bits)
  seg_t = jnp.where(decide, 0, s.seg_t)
  nxt = crossing(ep, s.cell, sub, draw, policy == RANDOM)
  moved = s.alive & (s.t < horizon)
  spent = jnp.where(moved, ep.cost[s.cell, nxt], 0)
  cell = jnp.where(moved, nxt, s.cell)
  t, seg_t = s.t + spent, seg_t + spent
  success = moved & (ep.room_type[cell] == ep.target) & (t <= horizon)
  return State(
    cell,
    t,
    seg_t,
    sub,
    s.counts,
    bits | (_types(ep, cell, K) & moved),
    s.decisions + decide,
    (seg_t >= N) | (ep.room_type[cell] == sub),
    s.alive & ~success & (t < horizon),
    jnp.where(success, t, s.reached),
  )


def make_play(horizon: int, num_types: int, buffer: int | None = None, stages: tuple | None = None):
  """play(model, episodes (E,), policy, N) -> (success (E,), steps (E,), decisions (E,)): the E episodes crossing by
  crossing until all have ended, paying only for the episodes still running and, for the planner, only for the
  ones that decide:
  - the running episodes are gathered into ever smaller batches (`stages`; default E, E / 2, E / 4, ... down to 64):
    a batch plays until its running episodes fit the next one (half the episodes end within two crossings, a few
    run to the horizon);
  - in each batch the deciders are gathered into half its slots (`buffer` in the first batch) for the posterior and
    Bellman-Ford; when more decide than fit (every episode decides at the first crossing), the whole batch is
    planned.
  The same outcomes either way (eval/bench/README.md: what each part buys)."""
  K = num_types

  def play(model: brm.Model, eps: Episode, policy, N):
    E = eps.target.shape[0]
    sizes = stages or _stages(E)
    if sizes[0] != E or any(b >= a for a, b in zip(sizes, sizes[1:])):
      raise ValueError(f"stages {sizes} must start at the {E} episodes and shrink")
    plan_all = jax.vmap(lambda ep, s: _plan(model, ep, s, K))
    cross = jax.vmap(lambda ep, s, d, p, dr: _cross(ep, s, d, p, dr, policy, N, horizon, K))
    last = eps.draws.shape[1]

    def run(eps, s, i, slots, until):
      """Crossings of one batch from crossing i while more than `until` of its episodes run: (i, state)."""
      n = eps.target.shape[0]

      def compact(decide, s):
        idx = jnp.nonzero(decide, size=slots, fill_value=0)[0]  # (slots,); spare slots replan episode 0, harmlessly
        take = lambda x: x[idx]  # noqa: E731
        planned = plan_all(jax.tree_util.tree_map(take, eps), jax.tree_util.tree_map(take, s))
        return jnp.zeros(n, jnp.int32).at[idx].set(planned)

      def step(carry):
        i, s = carry
        decide, s = jax.vmap(_observe)(s)
        if slots >= n:
          planned = plan_all(eps, s)
        else:
          planned = jax.lax.cond(decide.sum() > slots, lambda: plan_all(eps, s), lambda: compact(decide, s))
        return i + 1, cross(eps, s, decide, planned, eps.draws[:, i])

      def more(carry):
        i, s = carry
        return (i < last) & (s.alive.sum() > until)

      return jax.lax.while_loop(more, step, (i, s))

    s = jax.vmap(lambda ep: _start(ep, horizon, K))(eps)
    i, s = run(eps, s, jnp.int32(0), min(E, buffer or max(1, E // 2)), sizes[1] if len(sizes) > 1 else 0)
    for k, size in enumerate(sizes[1:], 1):
      # the running episodes (at most `size`) into a batch of their own; spare slots (index E) hold no episode
      idx = jnp.nonzero(s.alive, size=size, fill_value=E)[0]
      take = lambda x: x.at[idx].get(mode="fill", fill_value=0)  # noqa: E731
      sub = jax.tree_util.tree_map(take, s)  # a spare slot's alive is the fill: False
      until = sizes[k + 1] if k + 1 < len(sizes) else 0
      i, sub = run(jax.tree_util.tree_map(take, eps), sub, i, max(1, size // 2), until)
      s = jax.tree_util.tree_map(lambda a, b: a.at[idx].set(b, mode="drop"), s, sub)
    return s.reached <= horizon, s.reached, s.decisions

  return play


def _stages(E: int) -> tuple:
  """E, E // 2, E // 4, ... while a batch keeps at least 64 episodes."""
  sizes = [E]
  while sizes[-1] // 2 >= 64:
    sizes.append(sizes[-1] // 2)
  return tuple(sizes)


def crossings_for(spec, horizon: int) -> int:
  """Crossings enough to spend any horizon: the cheapest crossing is half a cell on either side of a door."""
  return int(np.ceil(horizon / np.floor(spec.cell_size / spec.actions["move_distance"]))) + 1
