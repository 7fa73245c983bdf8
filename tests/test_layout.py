"""Properties of the house sampler over thousands of layouts (hypothesis draws the seeds)."""

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxnav import world
from jaxnav.layout import SLOTS_PER_ROOM, make_grid, spawn_distance

SEEDS_PER_EXAMPLE = 64
EXAMPLES = 16  # 16 x 64 = 1,024 layouts
FREQ_SIGMAS = 4.0  # placement frequencies: |observed - expected| <= 4 binomial standard deviations (+1 count)


@pytest.fixture(scope="module")
def geoms_of(spec):
  return jax.jit(jax.vmap(lambda l: world.layout_geoms(spec, l)))


@pytest.fixture(scope="module")
def spawn_dist(spec):
  grid = make_grid(spec)
  return jax.jit(jax.vmap(lambda l: spawn_distance(l, grid)))


def box_distance(points, centres, halves):
  """(P, B) distance from 2-D points to axis-aligned boxes (0 inside)."""
  d = np.abs(points[:, None, :] - centres[None]) - halves[None]
  return np.linalg.norm(np.maximum(d, 0.0), axis=-1)


def check_layout(spec, grid, layout, geoms, dist_from_spawn):
  """Asserts every structural property of one layout (numpy arrays)."""
  radius = spec.robot["radius"]
  solid = (geoms.pos[:, 2] > 0) & (geoms.cls >= 1) & (geoms.cls < 2 + spec.num_furniture)
  centres, halves = geoms.pos[solid, :2], geoms.size[solid, :2]
  is_wall = geoms.cls[solid] == world.WALL_CLASS
  furn = np.flatnonzero(layout.furn_class >= 0)
  fp, fh = layout.furn_pos[furn], layout.furn_half[furn]

  # Furniture overlaps no wall and no other furniture (1 mm slack for touching faces).
  gap = np.abs(fp[:, None] - centres[None][:, is_wall]) - fh[:, None] - halves[None][:, is_wall]
  assert (gap.max(-1) > -1e-3).all(), "furniture overlaps a wall"
  ff = np.abs(fp[:, None] - fp[None]) - fh[:, None] - fh[None]
  np.fill_diagonal(ff[..., 0], 1.0)
  assert (ff.max(-1) > -1e-3).all(), "furniture overlaps furniture"
  # Nothing stands in a doorway: the door-wide passage 0.5 m either side of each door is free.
  for e in np.flatnonzero(layout.door):
    half = np.array([0.5, spec.door_width / 2]) if grid.edge_vertical[e] else np.array([spec.door_width / 2, 0.5])
    g = np.abs(fp - grid.edge_mid[e]) - fh - half
    assert (g.max(-1) > -1e-3).all(), "furniture blocks a door"

  # Spawn and every roadmap edge keep the robot clear of walls and furniture.
  assert box_distance(layout.spawn[None, :2], centres, halves).min() > radius, "spawn in collision"
  a, b = np.nonzero(np.triu(layout.node_adj))
  t = np.linspace(0, 1, 9)[None, :, None]
  pts = (grid.node_pos[a][:, None] * (1 - t) + grid.node_pos[b][:, None] * t).reshape(-1, 2)
  assert box_distance(pts, centres, halves).min() > radius, "a roadmap edge runs through an obstacle"

  # Every placed target is reachable from the spawn (through doors) at its landmark's approach pose.
  placed = layout.target_class >= 0
  assert placed.any(), "no target placed"
  approach = layout.approach_node(layout.target_furn[placed])
  assert np.isfinite(dist_from_spawn[approach]).all(), "a target is unreachable from the spawn"
  assert (layout.furn_class[layout.target_furn[placed]] >= 0).all(), "a target sits by an empty slot"
  assert len(set(layout.target_class[placed])) == placed.sum(), "target classes repeat"
  # The roadmap reaches every active node: the house is connected.
  assert np.isfinite(dist_from_spawn[layout.node_mask]).all(), "the house is not connected"
  assert np.isinf(dist_from_spawn[~layout.node_mask]).all()


@settings(max_examples=EXAMPLES, deadline=None, derandomize=False)
@given(seed=st.integers(0, 2**31 - 1))
def test_layout_properties(spec, sample_batch, geoms_of, spawn_dist, seed):
  batch = sample_batch(jax.random.split(jax.random.key(seed), SEEDS_PER_EXAMPLE))
  geoms = geoms_of(batch)
  dist = spawn_dist(batch)
  host = jax.tree_util.tree_map(np.asarray, (batch, geoms, dist))
  grid = make_grid(spec)
  for i in range(SEEDS_PER_EXAMPLE):
    layout, g, d = jax.tree_util.tree_map(lambda x: x[i], host)
    check_layout(spec, grid, layout, g, d)


def test_1024_distinct_valid_layouts(spec, layouts, geoms_of, spawn_dist):
  """One jit(vmap(sample_layout)) call over 1,024 keys: 1,024 different houses, each passing check_layout."""
  n = layouts.room_active.shape[0]
  assert n == 1024
  geoms = jax.tree_util.tree_map(np.asarray, geoms_of(layouts))
  dist = np.asarray(spawn_dist(layouts))
  grid = make_grid(spec)
  for i in range(n):
    check_layout(
      spec,
      grid,
      jax.tree_util.tree_map(lambda x: x[i], layouts),
      jax.tree_util.tree_map(lambda x: x[i], geoms),
      dist[i],
    )
  keys = {
    np.concatenate([layouts.room_type[i], layouts.furn_class[i], layouts.door[i], layouts.spawn[i].round(4)]).tobytes()
    for i in range(n)
  }
  assert len(keys) == n
  sizes = layouts.room_active.sum(1)
  assert sizes.min() >= spec.min_rooms and sizes.max() <= spec.max_rooms
  assert len(set(sizes)) == spec.max_rooms - spec.min_rooms + 1  # every house size occurs


def test_placement_frequencies_match_rules(spec, layouts):
  """Targets land by landmark classes with the rule set's probabilities, given the furniture present.

  For each placed target t, the expected probability of landmark class c is
  sum_j w[t, c] / sum_j w[t, c_j] over the house's furniture j; observed counts are compared with the summed
  expectations within FREQ_SIGMAS binomial standard deviations.
  """
  rules = spec.ruleset("keys")
  n_t, n_f = rules.shape
  observed = np.zeros((n_t, n_f))
  expected = np.zeros((n_t, n_f))
  variance = np.zeros((n_t, n_f))
  for i in range(layouts.room_active.shape[0]):
    cls = layouts.furn_class[i]
    present = cls[cls >= 0]
    for t, slot in zip(layouts.target_class[i], layouts.target_furn[i]):
      if t < 0:
        continue
      w = np.bincount(present, minlength=n_f) * rules[t]
      p = w / w.sum()
      observed[t, cls[slot]] += 1
      expected[t] += p
      variance[t] += p * (1 - p)
  assert observed.sum() > 3000
  assert observed[rules == 0].sum() == 0, "a target was placed by a landmark its rule excludes"
  assert (np.abs(observed - expected) <= FREQ_SIGMAS * np.sqrt(variance) + 1).all()


def test_room_adjacency_follows_prior(spec, layouts):
  """Room types that the prior favours as neighbours share doors more often than disfavoured ones."""
  grid = make_grid(spec)
  names = spec.room_names
  counts = np.zeros((len(names),) * 2)
  for i in range(layouts.room_active.shape[0]):
    for e in np.flatnonzero(layouts.door[i]):
      a, b = layouts.room_type[i][grid.edge_cells[e]]
      counts[a, b] += 1
      counts[b, a] += 1
  occurs = np.array([(layouts.room_type == r).sum() for r in range(len(names))], float)
  rate = counts / np.outer(occurs, occurs)  # doors per pair of rooms of those types
  k, d, g, o, bath, bed = (
    names.index(n) for n in ("kitchen", "dining_room", "garage", "outdoor", "bathroom", "bedroom")
  )
  assert rate[k, d] > 2 * rate[k, bath]
  assert rate[g, o] > 2 * rate[g, bed]
  assert rate[bed, bath] > 2 * rate[k, bath]


def test_graph_views(spec, layouts, sample_batch):
  batch = sample_batch(jax.random.split(jax.random.key(5), 4))
  grid = make_grid(spec)
  adj = np.asarray(jax.vmap(lambda l: l.room_adjacency(grid))(batch))
  assert adj.shape == (4, grid.num_cells, grid.num_cells) and (adj == adj.transpose(0, 2, 1)).all()
  member = np.asarray(jax.vmap(lambda l: l.room_furniture())(batch))
  assert member.shape == (4, grid.num_cells, grid.num_cells * SLOTS_PER_ROOM)
  assert (member.sum(1) == (np.asarray(batch.furn_class) >= 0)).all()  # each piece in exactly one room
  near = np.asarray(jax.vmap(lambda l: l.furniture_target())(batch))
  assert (near.sum(1) == (np.asarray(batch.target_class) >= 0)).all()
