"""Pure-JAX house sampler: rooms on a grid joined by doors, furniture by room type, targets by a hidden rule set."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import struct
from jaxnav.spec import SceneSpec

SLOTS_PER_ROOM = 4  # one piece of furniture per room corner, so furniture never blocks the doors or the centre
APPROACH_MARGIN = 0.25  # approach poses sit this far inside the free cross from the slot's inner corner


@dataclasses.dataclass(frozen=True, eq=False)
class Grid:
  """Static geometry of the cell grid, derived once from a spec (numpy)."""

  cell_center: np.ndarray  # (C, 2)
  edge_cells: np.ndarray  # (E, 2) cells on either side of each interior wall
  edge_vertical: np.ndarray  # (E,) True: wall runs along y (cells side by side in x)
  edge_mid: np.ndarray  # (E, 2) wall midpoint = door position
  ext_cell: np.ndarray  # (X,) cell owning each exterior wall
  ext_mid: np.ndarray  # (X, 2)
  ext_vertical: np.ndarray  # (X,)
  slot_sign: np.ndarray  # (4, 2) corner direction of each slot from the cell centre
  node_pos: np.ndarray  # (N, 2) roadmap nodes: C centres, E doors, 4C approach poses
  node_edges: np.ndarray  # (M, 2) candidate roadmap edges
  node_edge_gate: np.ndarray  # (M,) which interior edge gates this roadmap edge (-1: the cell's activity)
  node_edge_cell: np.ndarray  # (M,) cell whose activity the roadmap edge needs

  @property
  def num_cells(self):
    return len(self.cell_center)

  @property
  def num_edges(self):
    return len(self.edge_cells)

  @property
  def num_nodes(self):
    return len(self.node_pos)


def make_grid(spec: SceneSpec) -> Grid:
  """The spec's room grid and roadmap, derived once per (grid, cell size, slot clearance) and shared (read-only)."""
  return _grid(tuple(spec.grid), float(spec.cell_size), float(spec.slot_clearance))


@functools.lru_cache(maxsize=16)
def _grid(shape: tuple, s: float, slot_clearance: float) -> Grid:
  rows, cols = shape
  center = np.array([[(c + 0.5) * s, (r + 0.5) * s] for r in range(rows) for c in range(cols)])
  edges, vertical, mid = [], [], []
  for r in range(rows):
    for c in range(cols):
      i = r * cols + c
      if c + 1 < cols:
        edges.append((i, i + 1))
        vertical.append(True)
        mid.append(((c + 1) * s, (r + 0.5) * s))
      if r + 1 < rows:
        edges.append((i, i + cols))
        vertical.append(False)
        mid.append(((c + 0.5) * s, (r + 1) * s))
  ext_cell, ext_mid, ext_vertical = [], [], []
  for r in range(rows):
    for c in range(cols):
      i = r * cols + c
      for cond, m, v in (
        (c == 0, (c * s, (r + 0.5) * s), True),
        (c == cols - 1, ((c + 1) * s, (r + 0.5) * s), True),
        (r == 0, ((c + 0.5) * s, r * s), False),
        (r == rows - 1, ((c + 0.5) * s, (r + 1) * s), False),
      ):
        if cond:
          ext_cell.append(i)
          ext_mid.append(m)
          ext_vertical.append(v)
  sign = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], float)
  approach = slot_clearance - APPROACH_MARGIN
  n_c, n_e = len(center), len(edges)
  node_pos = np.concatenate([center, np.array(mid), (center[:, None, :] + approach * sign[None]).reshape(-1, 2)])
  node_edges, gate, cell = [], [], []
  for e, (a, b) in enumerate(edges):  # centre -- door -- centre, open only through a door
    for x in (a, b):
      node_edges.append((x, n_c + e))
      gate.append(e)
      cell.append(x)
  for x in range(n_c):  # centre -- approach pose, straight through the free square
    for k in range(SLOTS_PER_ROOM):
      node_edges.append((x, n_c + n_e + x * SLOTS_PER_ROOM + k))
      gate.append(-1)
      cell.append(x)
  grid = Grid(
    center,
    np.array(edges),
    np.array(vertical),
    np.array(mid),
    np.array(ext_cell),
    np.array(ext_mid),
    np.array(ext_vertical),
    sign,
    node_pos,
    np.array(node_edges),
    np.array(gate),
    np.array(cell),
  )
  for field in dataclasses.fields(grid):
    getattr(grid, field.name).setflags(write=False)  # shared by every caller of make_grid
  return grid


@struct.dataclass
class Layout:
  """One sampled house. C cells, E interior walls, S = 4C furniture slots, T target slots, N roadmap nodes.

  Graph views (room_adjacency, room_furniture, furniture_target) are for one layout; vmap them over batches.
  """

  room_active: jax.Array  # (C,) bool
  room_type: jax.Array  # (C,) int32, -1 where inactive
  door: jax.Array  # (E,) bool, a door in interior wall e
  furn_class: jax.Array  # (S,) int32, -1 for an empty slot
  furn_pos: jax.Array  # (S, 2) footprint centre
  furn_half: jax.Array  # (S, 2) footprint half-extents (after rotation)
  target_class: jax.Array  # (T,) int32, -1 for an unused slot
  target_furn: jax.Array  # (T,) int32 furniture slot the target sits next to
  target_pos: jax.Array  # (T, 2)
  spawn: jax.Array  # (3,) x, y, yaw
  spawn_cell: jax.Array  # () int32
  node_mask: jax.Array  # (N,) bool
  node_adj: jax.Array  # (N, N) bool roadmap edges
  node_dist: jax.Array  # (N, N) geodesic distance along the roadmap, inf if unreachable

  @property
  def furn_mask(self):
    return self.furn_class >= 0

  @property
  def target_mask(self):
    return self.target_class >= 0

  def room_adjacency(self, grid: Grid) -> jax.Array:
    """(C, C) bool: rooms joined by a door."""
    a, b = grid.edge_cells.T
    adj = jnp.zeros((grid.num_cells,) * 2, bool).at[a, b].set(self.door).at[b, a].set(self.door)
    return adj

  def room_furniture(self) -> jax.Array:
    """(C, S) bool: furniture membership of each room."""
    member = jnp.repeat(jnp.eye(self.room_active.shape[0], dtype=bool), SLOTS_PER_ROOM, axis=-1)
    return member & self.furn_mask[None, :]

  def furniture_target(self) -> jax.Array:
    """(S, T) bool: target t sits near furniture s."""
    slots = jnp.arange(self.furn_class.shape[0])[:, None]
    return (slots == self.target_furn[None, :]) & self.target_mask[None, :]

  def approach_node(self, slot):
    """Roadmap node index of the pose in interaction range of a furniture slot."""
    return self.room_active.shape[-1] + self.door.shape[-1] + slot


def categorical(key, weights):
  """Samples an index with probability proportional to non-negative weights (last axis)."""
  logits = jnp.where(weights > 0, jnp.log(jnp.maximum(weights, 1e-30)), -jnp.inf)
  return jax.random.categorical(key, logits)


def sample_layout(
  key: jax.Array, spec: SceneSpec, rules: jax.Array, geodesic: bool = True, first_targets: jax.Array | None = None
) -> Layout:
  """Samples one house. `rules` (T, F): P(landmark class | target), the hidden placement model.

  Pure and jittable; vmap over keys (and over rules, for several placement models) for batches.
  The house (rooms, doors, furniture, roadmap) comes first; `place_objects` then adds targets and spawn.
  `geodesic=False` skips the all-pairs shortest paths (node_dist is then the one-edge distance matrix).
  `first_targets`: see `place_objects`.
  """
  grid = make_grid(spec)
  n_cells, n_edges = grid.num_cells, grid.num_edges
  ea, eb = jnp.asarray(grid.edge_cells[:, 0]), jnp.asarray(grid.edge_cells[:, 1])
  affinity = jnp.asarray(spec.room_affinity, jnp.float32)
  base = jnp.asarray(spec.room_weight, jnp.float32)
  (k_n, k_start, k_type0, k_grow, k_door, k_furn, k_rot, k_jit, k_objects) = jax.random.split(key, 9)

  # Rooms: grow a connected set from a random cell; each new room's type depends on the room it opens from.
  n_rooms = jax.random.randint(k_n, (), spec.min_rooms, spec.max_rooms + 1)
  start = jax.random.randint(k_start, (), 0, n_cells)
  type0 = categorical(k_type0, base)
  active = jnp.zeros(n_cells, bool).at[start].set(True)
  room_type = jnp.full(n_cells, -1, jnp.int32).at[start].set(type0)
  door = jnp.zeros(n_edges, bool)

  def grow(i, carry):
    active, room_type, door = carry
    k_edge, k_type = jax.random.split(jax.random.fold_in(k_grow, i))
    frontier = active[ea] ^ active[eb]  # (E,) walls between the house and a free cell
    e = categorical(k_edge, frontier.astype(jnp.float32))
    parent, child = jnp.where(active[ea[e]], ea[e], eb[e]), jnp.where(active[ea[e]], eb[e], ea[e])
    used = jnp.zeros(spec.num_rooms, bool).at[room_type].set(True, mode="drop")
    w = base * affinity[room_type[parent]] * jnp.where(used, spec.repeat_penalty, 1.0)
    add = (i < n_rooms) & frontier.any()
    active = active.at[child].set(active[child] | add)
    room_type = room_type.at[child].set(jnp.where(add, categorical(k_type, w), room_type[child]))
    door = door.at[e].set(door[e] | add)
    return active, room_type, door

  active, room_type, door = jax.lax.fori_loop(1, n_cells, grow, (active, room_type, door))
  both = active[ea] & active[eb]
  door = door | (both & jax.random.bernoulli(k_door, spec.extra_door_prob, (n_edges,)))

  # Furniture: one optional piece per room corner, class drawn from the room type's distribution.
  n_slots = n_cells * SLOTS_PER_ROOM
  f_weight = jnp.asarray(spec.furniture_weight, jnp.float32)  # (K, F)
  slot_type = jnp.repeat(room_type, SLOTS_PER_ROOM)  # (S,)
  w = jnp.concatenate([f_weight[slot_type], jnp.asarray(spec.empty_weight, jnp.float32)[slot_type, None]], -1)
  choice = categorical(k_furn, w)
  furn_class = jnp.where((choice < spec.num_furniture) & (slot_type >= 0), choice, -1).astype(jnp.int32)
  size = jnp.asarray(spec.furniture_size, jnp.float32)[jnp.maximum(furn_class, 0)]  # (S, 2)
  size = jnp.where(jax.random.bernoulli(k_rot, 0.5, (n_slots, 1)), size[:, ::-1], size)
  half = size / 2
  # Each piece stands against the two walls of its corner, then slides along one of them at random.
  sign = jnp.tile(jnp.asarray(grid.slot_sign, jnp.float32), (n_cells, 1))  # (S, 2)
  centre = jnp.repeat(jnp.asarray(grid.cell_center, jnp.float32), SLOTS_PER_ROOM, axis=0)
  inner = spec.cell_size / 2 - spec.wall_thickness / 2 - 0.05  # distance centre -> slot's wall-side bound
  k_u, k_axis = jax.random.split(k_jit)
  slide = jax.random.uniform(k_u, (n_slots,)) * (spec.slot_extent - 2 * half.max(-1))
  slide_axis = jax.random.bernoulli(k_axis, 0.5, (n_slots,))
  offset = inner - half - jnp.stack([jnp.where(slide_axis, slide, 0.0), jnp.where(slide_axis, 0.0, slide)], -1)
  furn_pos = centre + sign * offset
  furn_half = jnp.where(furn_class[:, None] >= 0, half, 0.0)

  # Roadmap over free space, and its all-pairs geodesic distances (Floyd-Warshall).
  node_pos = jnp.asarray(grid.node_pos, jnp.float32)
  ne = jnp.asarray(grid.node_edges)
  gate = jnp.asarray(grid.node_edge_gate)
  edge_on = active[jnp.asarray(grid.node_edge_cell)] & jnp.where(gate >= 0, door[jnp.maximum(gate, 0)], True)
  n_nodes = grid.num_nodes
  node_adj = jnp.zeros((n_nodes, n_nodes), bool).at[ne[:, 0], ne[:, 1]].set(edge_on).at[ne[:, 1], ne[:, 0]].set(edge_on)
  node_mask = jnp.concatenate([active, door, jnp.repeat(active, SLOTS_PER_ROOM)])
  length = jnp.linalg.norm(node_pos[:, None] - node_pos[None], axis=-1)
  dist = jnp.where(node_adj, length, jnp.inf).at[jnp.arange(n_nodes), jnp.arange(n_nodes)].set(0.0)
  if geodesic:
    dist = jax.lax.fori_loop(0, n_nodes, lambda k, d: jnp.minimum(d, d[:, k, None] + d[None, k, :]), dist)

  empty_targets = jnp.full(spec.target_slots, -1, jnp.int32)
  house = Layout(
    room_active=active,
    room_type=room_type,
    door=door,
    furn_class=furn_class,
    furn_pos=furn_pos,
    furn_half=furn_half,
    target_class=empty_targets,
    target_furn=jnp.zeros_like(empty_targets),
    target_pos=jnp.zeros((spec.target_slots, 2)),
    spawn=jnp.zeros(3),
    spawn_cell=jnp.zeros((), jnp.int32),
    node_mask=node_mask,
    node_adj=node_adj,
    node_dist=dist,
  )
  return place_objects(k_objects, spec, house, rules, first_targets)


def place_objects(
  key: jax.Array, spec: SceneSpec, house: Layout, rules: jax.Array, first_targets: jax.Array | None = None
) -> Layout:
  """(Re-)places the target objects and the robot's spawn in a house: the same map, new object positions.

  Targets are distinct classes among those the house can host, each next to a landmark instance drawn with
  probability ∝ rules[target, landmark class] (the hidden placement model). `first_targets` (T,) bool
  restricts the first slot's class to those (when the house can host one): an episode's target from a split.
  """
  grid = make_grid(spec)
  k_tgt, k_spawn = jax.random.split(key)
  furn_class, furn_pos, furn_half, active = house.furn_class, house.furn_pos, house.furn_half, house.room_active
  sign = jnp.tile(jnp.asarray(grid.slot_sign, jnp.float32), (grid.num_cells, 1))  # (S, 2)
  rules = jnp.asarray(rules, jnp.float32)
  n_targets = rules.shape[0]
  present = furn_class >= 0
  hosts = jnp.where(present[None, :], rules[:, jnp.maximum(furn_class, 0)], 0.0)  # (T_classes, S)

  allowed_first = jnp.ones(n_targets, bool) if first_targets is None else first_targets

  def place(taken, k):
    k_cls, k_inst = jax.random.split(k)
    feasible = (hosts.sum(-1) > 0) & ~taken
    preferred = feasible & jnp.where(taken.any(), True, allowed_first)  # restriction on the first slot only
    cls = categorical(k_cls, jnp.where(preferred.any(), preferred, feasible).astype(jnp.float32))
    inst = categorical(k_inst, hosts[cls])
    ok = feasible.any()
    return taken.at[cls].set(taken[cls] | ok), (jnp.where(ok, cls, -1), inst)

  _, (target_class, target_furn) = jax.lax.scan(
    place, jnp.zeros(n_targets, bool), jax.random.split(k_tgt, spec.target_slots)
  )
  target_class = target_class.astype(jnp.int32)
  target_furn = target_furn.astype(jnp.int32)
  # On the floor at the furniture's corner facing the room centre; several targets line up along its front.
  corner = furn_pos[target_furn] - sign[target_furn] * furn_half[target_furn]
  gap = spec.target_half_size + 0.03
  along = 2.5 * spec.target_half_size * jnp.arange(spec.target_slots, dtype=jnp.float32)
  target_pos = corner - sign[target_furn] * jnp.stack([gap + along, jnp.full_like(along, gap)], -1)

  # Spawn: inside the furniture-free square around a random room's centre.
  k_cell, k_xy, k_yaw = jax.random.split(k_spawn, 3)
  spawn_cell = categorical(k_cell, active.astype(jnp.float32)).astype(jnp.int32)
  reach = spec.slot_clearance - spec.robot["radius"] - 0.05
  xy = jnp.asarray(grid.cell_center, jnp.float32)[spawn_cell] + jax.random.uniform(
    k_xy, (2,), minval=-reach, maxval=reach
  )
  spawn = jnp.concatenate([xy, jax.random.uniform(k_yaw, (1,), minval=-jnp.pi, maxval=jnp.pi)])

  return house.replace(
    target_class=target_class, target_furn=target_furn, target_pos=target_pos, spawn=spawn, spawn_cell=spawn_cell
  )


def make_generator(spec: SceneSpec, rules):
  """`generator(key) -> Layout` for one spec and placement model (the injected-callable convention)."""
  rules = jnp.asarray(rules, jnp.float32)
  return lambda key: sample_layout(key, spec, rules)


def fixed_generator(layout: Layout):
  """`generator(key) -> layout`, always the same house: a tiny deterministic generator for tests."""
  return lambda key: layout


def spawn_distance(layout: Layout, grid: Grid) -> jax.Array:
  """(N,) geodesic distance from the spawn pose to every roadmap node (straight to its room centre first)."""
  centre = jnp.asarray(grid.cell_center, jnp.float32)[layout.spawn_cell]
  return jnp.linalg.norm(layout.spawn[:2] - centre) + layout.node_dist[layout.spawn_cell]
