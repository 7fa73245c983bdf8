"""Bayesian relational memory (BRM, Wu et al. 2019): Bernoulli edges over room types (and room–object pairs), a prior
by maximum likelihood from training houses, the posterior by Bayes' rule in log space, and Eq. 3's planner.

Pure JAX; every function is for one house or episode — vmap over batches. K room types, O object classes.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.layout import Layout, make_grid
from jaxnav.spec import SceneSpec

EPS = 1e-4  # the reference code's probability for a pair never counted (and its floor on any edge)
PSI_0 = 0.001  # P(a positive observation | not connected) (BRM's appendix C)
PSI_1 = 0.15  # P(a negative observation | connected): a wrong observation of a true edge (appendix C)


class Model(NamedTuple):
  """BRM's parameters ψ: the prior ψ_z of each room-type pair (K, K) (symmetric) and of each room type holding
  each object class (K, O), and the observation noise ψ_y (two scalars, as the paper assigns them to all edges)."""

  rooms: jax.Array  # (K, K) P(z_ij = 1): types i and j are connected (a door joins rooms of the two types)
  objects: jax.Array  # (K, O) P(a room of type i holds an instance of object class j)
  psi0: jax.Array  # () P(y = 1 | z = 0)
  psi1: jax.Array  # () P(y = 0 | z = 1)


class Counts(NamedTuple):
  """Observations gathered in one episode: positive and negative samples of every room-type pair (K, K)."""

  pos: jax.Array
  neg: jax.Array


# ---------------------------------------------------------------------------------------------- the prior ψ_z
def house_facts(spec: SceneSpec, layout: Layout):
  """((K,) room types present, (K, K) pairs whose types both occur — two rooms for i = i —, (K, K) pairs a door
  joins, (K, O) object classes each type's rooms hold) for one house: the labels a training house gives."""
  grid = make_grid(spec)
  K = spec.num_rooms
  kind = jax.nn.one_hot(layout.room_type, K, dtype=jnp.float32)  # (C, K), 0 where inactive
  count = kind.sum(0)  # (K,)
  both = (count[:, None] > 0) & (count[None, :] > 0)
  both = both & ~(jnp.eye(K, dtype=bool) & (count[:, None] < 2))  # i = i needs two rooms
  door = layout.room_adjacency(grid).astype(jnp.float32)  # (C, C)
  joined = (kind.T @ door @ kind) > 0  # (K, K)
  slot_room = jnp.repeat(jnp.arange(grid.num_cells), layout.furn_class.shape[0] // grid.num_cells)
  holds_class = jax.nn.one_hot(layout.target_class, spec.num_targets, dtype=jnp.float32)  # (T, O)
  room_of_target = jax.nn.one_hot(slot_room[layout.target_furn], grid.num_cells) * layout.target_mask[:, None]
  holds = (kind.T @ room_of_target.T @ holds_class) > 0  # (K, O)
  return count > 0, both, joined & both, holds


def mle_prior(spec: SceneSpec, layouts: Layout, psi0: float = PSI_0, psi1: float = PSI_1) -> Model:
  """BRM's Eq. 4 from a batch of training houses (H, ...): θ_ij = positives / samples over the houses where both
  types occur (a door between them is a positive sample of z_ij), ε where a pair was never sampled; the same for
  room–object pairs over the houses with a room of the type."""
  present, both, joined, holds = jax.vmap(lambda l: house_facts(spec, l))(layouts)
  rooms = _ratio(joined.sum(0), both.sum(0))
  objects = _ratio(holds.sum(0), present.sum(0)[:, None] * jnp.ones(holds.shape[-1]))
  return Model(rooms, objects, jnp.float32(psi0), jnp.float32(psi1))


def exploration_prior(
  spec: SceneSpec, layouts: Layout, key, trials: int = 25, moves: int = 3, psi0: float = PSI_0, psi1: float = PSI_1
) -> Model:
  """The paper's alternative estimate: a sample of z_ij is whether random exploration from a room of type i
  reaches one of type j. Here a random walk of `moves` door crossings on the house's door graph (a uniformly
  drawn door each move), `trials` walks from every room; symmetrised as the reference code does."""
  grid = make_grid(spec)
  K = spec.num_rooms

  def house(layout, k):
    kind = jax.nn.one_hot(layout.room_type, K, dtype=jnp.float32)  # (C, K), 0 where inactive
    door = layout.room_adjacency(grid)
    walks = jax.vmap(
      lambda kk: jax.vmap(lambda c, k3: _walk(door, c, k3, moves))(
        jnp.arange(grid.num_cells), jax.random.split(kk, grid.num_cells)
      )
    )(jax.random.split(k, trials))
    seen = jax.nn.one_hot(walks, grid.num_cells).max(-2)  # (trials, C, C) visited
    reached = (seen @ kind) > 0  # (trials, C, K)
    present = kind.sum(0) > 0
    pos = jnp.einsum("ci,tcj->ij", kind, reached.astype(jnp.float32)) * present[None, :]  # walks i -> reached j
    cnt = kind.sum(0)[:, None] * trials * present[None, :]  # walks from i, j present
    return pos, cnt

  pos, cnt = jax.vmap(house)(layouts, jax.random.split(key, jax.tree_util.tree_leaves(layouts)[0].shape[0]))
  pos, cnt = pos.sum(0), cnt.sum(0)
  present, _, _, holds = jax.vmap(lambda l: house_facts(spec, l))(layouts)
  rooms = _ratio(pos + pos.T, cnt + cnt.T)
  objects = _ratio(holds.sum(0), present.sum(0)[:, None] * jnp.ones(holds.shape[-1]))
  return Model(rooms, objects, jnp.float32(psi0), jnp.float32(psi1))


def _walk(door, cell, key, moves):
  """(moves + 1,) cells of one random walk on a door graph (C, C) from `cell`; a room without doors stays."""

  def move(c, k):
    nxt = jax.random.categorical(k, jnp.where(door[c], 0.0, -jnp.inf))
    nxt = jnp.where(door[c].any(), nxt, c)
    return nxt, nxt

  _, cells = jax.lax.scan(move, cell, jax.random.split(key, moves))
  return jnp.concatenate([cell[None], cells])


def _ratio(pos, cnt):
  return jnp.where(cnt > 0, jnp.clip(pos / jnp.maximum(cnt, 1), EPS, 1 - EPS), EPS)


# ---------------------------------------------------------------------------------------------- the posterior
def no_counts(K: int) -> Counts:
  return Counts(jnp.zeros((K, K)), jnp.zeros((K, K)))


def observe(counts: Counts, bits: jax.Array) -> Counts:
  """BRM §4.2: B = the room bits OR-ed over the last exploration; every pair of types both in B is a positive
  sample, every pair with one in B and the other not a negative one (a type with itself: no sample)."""
  b = bits.astype(jnp.float32)
  off = 1.0 - jnp.eye(b.shape[-1])
  pos = jnp.outer(b, b) * off
  neg = (b[:, None] + b[None, :] == 1) * off
  return Counts(counts.pos + pos, counts.neg + neg)


def log_posterior(model: Model, counts: Counts) -> jax.Array:
  """(K, K) log P(z_ij = 1 | observations) by Bayes' rule in log space: W0 = (1 − p) (1 − ψ0)^neg ψ0^pos,
  W1 = p ψ1^neg (1 − ψ1)^pos, posterior W1 / (W0 + W1) = 1 / (1 + W0 / W1), kept within [ε, 1 − ε] as the prior
  is: a known edge still costs the planner −log(1 − ε), so in float32 a detour over it (there and back) never ties
  with the direct route and the planner cannot cycle between two rooms it has seen joined."""
  p = model.rooms
  w0 = jnp.log1p(-p) + counts.neg * jnp.log1p(-model.psi0) + counts.pos * jnp.log(model.psi0)
  w1 = jnp.log(p) + counts.neg * jnp.log(model.psi1) + counts.pos * jnp.log1p(-model.psi1)
  return jnp.clip(-jnp.logaddexp(w0 - w1, 0.0), np.log(EPS), np.log1p(-EPS))


# ---------------------------------------------------------------------------------------------- the planner
def path_costs(log_p: jax.Array, goal) -> jax.Array:
  """(K,) −log of the most likely path's probability from every type to `goal` (0 at the goal): Bellman-Ford on
  edge costs −log p, K − 1 rounds (the most a simple path over K types needs). The min over next types is
  unrolled into elementwise minimums: on XLA's CPU a reduction over a short minor axis, vmapped over thousands of
  episodes, cost 15x the whole rest of a guided episode (eval/bench/README.md)."""
  K = log_p.shape[-1]
  cost = -log_p
  d = jnp.where(jnp.arange(K) == goal, 0.0, jnp.inf)
  for _ in range(K - 1):
    best = d
    for j in range(K):
      best = jnp.minimum(best, cost[:, j] + d[j])
    d = best
  return d


def plan(log_p: jax.Array, current: jax.Array, goal) -> tuple[jax.Array, jax.Array]:
  """BRM's Eq. 3: (the first sub-target of the most likely path from the room types in `current` ((K,) bool,
  s_s) to `goal`, that path's log-probability). Staying is no step: the next type differs from the current
  ones; inside the goal the sub-target is the goal. Ties go to the lowest type index."""
  K = log_p.shape[-1]
  d = path_costs(log_p, goal)  # (K,)
  cost = -log_p
  first = jnp.full(K, jnp.inf)  # cheapest edge from a current type
  for i in range(K):
    first = jnp.where(current[i], jnp.minimum(first, cost[i]), first)
  via = jnp.where(current, jnp.inf, first + d)  # (K,) by next type
  best, value = jnp.int32(0), via[0]
  for j in range(1, K):
    better = via[j] < value
    best, value = jnp.where(better, j, best), jnp.where(better, via[j], value)
  at_goal = current[goal]
  return jnp.where(at_goal, goal, best).astype(jnp.int32), jnp.where(at_goal, 0.0, -value)


def object_room(log_p: jax.Array, objects: jax.Array, current: jax.Array, target_object) -> jax.Array:
  """BRM §5.5 with an object target: the room type maximising P(reach it) · P(it holds the object), the goal to
  plan to."""
  reach = jax.vmap(lambda g: jnp.min(jnp.where(current, path_costs(log_p, g), jnp.inf)))(jnp.arange(log_p.shape[-1]))
  return jnp.argmax(-reach + jnp.log(objects[:, target_object])).astype(jnp.int32)
