"""Knowledge graphs of object relations counted in training houses (jaxnav's stand-in for Visual Genome): the
object graph (same room or near), distil-adapt's multi-channel graph (one channel per room type plus identity),
and MGRL's structure update (objects seen close in adjacent steps become neighbours).

Nodes are the object classes: the spec's furniture then its targets (N = F + T), node n being scan class n + 2
(the scan's 0 and 1 are nothing and wall). All functions are pure; `cooccurrence` counts one house (vmap and
sum for many, `count`).
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.config import option
from jaxnav.layout import SLOTS_PER_ROOM, Layout
from jaxnav.spec import SceneSpec

FIRST_OBJECT_CLASS = 2  # scan class of node 0


class Counts(NamedTuple):
  """Co-occurrence counts over houses. Diagonals count the rooms (or targets) an object appears in."""

  houses: jax.Array  # () houses counted
  same_room: jax.Array  # (K, N, N) rooms of type k holding both objects (diagonal: rooms holding the object)
  near: jax.Array  # (N, N) [furniture node, target node]: target instances placed beside that furniture


class Graphs(NamedTuple):
  """The prior graphs an agent starts from (0/1 float32)."""

  objects: jax.Array  # (N, N) same room or near, no self-loops (GCN-input's and MGRL's prior)
  rooms: jax.Array  # (K + 1, N, N) co-occurrence per room type, then identity (distil-adapt's channels)


def num_nodes(spec: SceneSpec) -> int:
  return spec.num_furniture + spec.num_targets


def cooccurrence(spec: SceneSpec, layout: Layout) -> Counts:
  """The counts of one house: which objects share each room, which target sits beside which furniture."""
  n, f, k = num_nodes(spec), spec.num_furniture, spec.num_rooms
  cells = layout.room_active.shape[0]
  furn_cell = jnp.arange(layout.furn_class.shape[0]) // SLOTS_PER_ROOM  # (S,)
  target_cell = furn_cell[layout.target_furn]  # (T,)
  node_of = lambda cls, offset: jnp.where(cls >= 0, cls + offset, n)  # noqa: E731  # n: a dropped row
  present = jnp.zeros((cells, n + 1), jnp.float32)
  present = present.at[furn_cell, node_of(layout.furn_class, 0)].max(1.0)
  present = present.at[target_cell, node_of(layout.target_class, f)].max(1.0)[:, :n]  # (C, N) 0/1
  room_type = jax.nn.one_hot(jnp.where(layout.room_active, layout.room_type, -1), k)  # (C, K), inactive: 0
  same_room = jnp.einsum("ck,cn,cm->knm", room_type, present, present)
  furn_node = layout.furn_class[layout.target_furn]  # (T,)
  near = (
    jnp.zeros((n + 1, n + 1))
    .at[node_of(furn_node, 0), node_of(layout.target_class, f)]
    .add(layout.target_mask & (furn_node >= 0))[:n, :n]
  )
  return Counts(jnp.ones(()), same_room, near)


def count(spec: SceneSpec, layouts: Layout) -> Counts:
  """The counts summed over a batch of houses (leading axis H)."""
  return jax.tree_util.tree_map(lambda x: x.sum(0), jax.vmap(lambda one: cooccurrence(spec, one))(layouts))


def share(pair: jax.Array, single: jax.Array) -> jax.Array:
  """pair_ij / min(single_i, single_j): the share of the rarer object's appearances it makes with the other
  (0 where either never appears). pair: (..., N, N), single: (..., N)."""
  rarer = jnp.minimum(single[..., :, None], single[..., None, :])
  return jnp.where(rarer > 0, pair / jnp.maximum(rarer, 1), 0.0)


def build(
  counts: Counts, room_threshold: float = 0.5, near_threshold: float = 0.2, min_share_of_houses: float = 0.01
) -> Graphs:
  """Edges where two objects share at least `room_threshold` of the rarer one's rooms (a room-type channel: of
  its rooms of that type), or a target sits beside a furniture class in `near_threshold` of the target's
  placements; a pair counted fewer times than `min_share_of_houses` × houses is noise and gets no edge."""
  n = counts.near.shape[0]
  enough = lambda c: c >= min_share_of_houses * counts.houses  # noqa: E731
  per_type = jnp.diagonal(counts.same_room, axis1=1, axis2=2)  # (K, N)
  rooms = (share(counts.same_room, per_type) >= room_threshold) & enough(counts.same_room)
  total = counts.same_room.sum(0)
  same = (share(total, jnp.diagonal(total)) >= room_threshold) & enough(total)
  placements = counts.near.sum(0)  # (N,) per target node
  near = (counts.near >= near_threshold * placements) & (placements > 0) & enough(counts.near)
  off = ~jnp.eye(n, dtype=bool)
  objects = (same | near | near.T) & off
  rooms = jnp.concatenate([rooms & off, jnp.eye(n, dtype=bool)[None]])
  return Graphs(objects.astype(jnp.float32), rooms.astype(jnp.float32))


def nearest_depth(classes: jax.Array, depth: jax.Array, nodes: int) -> jax.Array:
  """(..., N) the depth of the nearest ray hitting each object (inf where none does); classes, depth: (..., R).
  A scatter-min per scan: 5x faster on a CPU than comparing every ray with every node."""
  node = classes.astype(jnp.int32) - FIRST_OBJECT_CLASS
  node = jnp.where(node >= 0, node, nodes)  # nothing and wall: a dropped slot
  scan = lambda n, d: jnp.full(nodes + 1, jnp.inf, d.dtype).at[n].min(d)[:nodes]  # noqa: E731
  for _ in range(node.ndim - 1):
    scan = jax.vmap(scan)
  return scan(node, depth)


def close_objects(spec: SceneSpec, classes: jax.Array, depth: jax.Array, distance: float) -> jax.Array:
  """(..., N) bool: the objects some ray hits within `distance` metres. classes, depth: (..., R)."""
  return nearest_depth(classes, depth, num_nodes(spec)) <= distance


def structure_update(adj: jax.Array, counts: jax.Array, close: jax.Array, start: jax.Array, threshold: int = 1):
  """MGRL's online structure update: objects close at consecutive steps of one episode become neighbours once
  seen so `threshold` times (1: the paper's rule, no threshold beyond 'close'); the graph only grows and is frozen
  at evaluation. adj, counts: (N, N), counts capped at the threshold; close: (T, B, N) bool; start: (T, B) bool,
  an episode begins at step t. Returns (adj, counts)."""
  prev, now = close[:-1], close[1:] & ~start[1:, :, None]  # pairs (t − 1, t)
  one_way = jnp.einsum("tbn,tbm->nm", prev.astype(jnp.float32), now.astype(jnp.float32))
  both = (prev & now).astype(jnp.float32)  # close at both steps: n then m and m then n are one sighting
  seen = one_way + one_way.T - jnp.einsum("tbn,tbm->nm", both, both)  # sightings per (step, env) of each pair
  seen = seen * (1 - jnp.eye(adj.shape[0], dtype=seen.dtype))
  counts = jnp.minimum(counts + seen, threshold)
  return jnp.maximum(adj, (counts >= threshold).astype(adj.dtype)), counts


@dataclasses.dataclass(frozen=True)
class Priors:
  """The knowledge graphs of the graph agents, counted in the first training houses."""

  prior_houses: int = option(
    1024, "training houses the prior graphs are counted in (the pool's first; at most the pool)", min=1
  )
  room_threshold: float = option(0.5, "an edge where two objects share this fraction of the rarer one's rooms")
  near_threshold: float = option(0.2, "an edge where a target sits beside a furniture class this often")
  min_share_of_houses: float = option(0.01, "pairs met in fewer houses than this fraction get no edge")
  structure_count: int = option(
    1,
    "MGRL's structure update: a pair seen close at consecutive steps this often becomes an edge (1: the paper's rule)",
    min=1,
  )


def from_houses(P: Priors, spec: SceneSpec, layouts: Layout) -> Graphs:
  """The graphs counted in the first `P.prior_houses` of the (H, ...) layouts."""
  first = jax.tree_util.tree_map(lambda x: x[: P.prior_houses], layouts)
  return build(count(spec, first), P.room_threshold, P.near_threshold, P.min_share_of_houses)
