"""The keys paper's graph-level search ("Where are the keys?"): pick pose nodes on a semantic map until the target
is found.

The map of a house has pose nodes (the free-space roadmap; feature 0) and landmark nodes (its furniture; feature
= the class's word vector). Pose–pose edges join poses the robot can travel between, pose–landmark edges join a
landmark to the pose in interaction range of it. Target objects are not in the map. An episode succeeds if one of
the first `max_picks` visited poses is connected to the landmark the target lies next to.
"""

import jax
import jax.numpy as jnp

from jaxnav import layout as layout_lib
from jaxnav import struct
from jaxnav.spec import SceneSpec

MAX_PICKS = 10


@struct.dataclass
class KeysTask:
  """One episode's map and target. P pose nodes then S landmark nodes: N = P + S."""

  node_class: jax.Array  # (N,) int32 furniture class of landmark nodes, -1 for pose nodes
  adj: jax.Array  # (N, N) float32 map edges (symmetric, no self-loops)
  pose_mask: jax.Array  # (N,) bool valid pose nodes (what the agent may pick)
  goal: jax.Array  # (N,) bool pose nodes in reach of the target
  prior: jax.Array  # (N,) P(target in reach of this pose) under the hidden model (oracle only)
  target: jax.Array  # () int32 target class
  n_pose: int = struct.field(static=True, default=0)  # P: nodes [0, P) are poses, [P, N) landmark slots


def map_graph(layout: layout_lib.Layout):
  """(N,) node classes, (N, N) adjacency and (N,) valid-pose mask of a layout's semantic map."""
  n_pose = layout.node_mask.shape[0]
  n_slot = layout.furn_class.shape[0]
  approach = layout.approach_node(jnp.arange(n_slot))  # (S,) pose node in reach of each landmark slot
  near = jnp.zeros((n_pose, n_slot)).at[approach, jnp.arange(n_slot)].set(layout.furn_mask.astype(jnp.float32))
  adj = jnp.block([[layout.node_adj.astype(jnp.float32), near], [near.T, jnp.zeros((n_slot, n_slot))]])
  node_class = jnp.concatenate([jnp.full(n_pose, -1, jnp.int32), jnp.where(layout.furn_mask, layout.furn_class, -1)])
  pose_mask = jnp.concatenate([layout.node_mask, jnp.zeros(n_slot, bool)])
  return node_class, adj, pose_mask


def make_task(layout: layout_lib.Layout, slot: jax.Array, rules: jax.Array) -> KeysTask:
  """The map of `layout` with its target slot `slot` as the episode's target."""
  n_pose = layout.node_mask.shape[0]
  n_slot = layout.furn_class.shape[0]
  approach = layout.approach_node(jnp.arange(n_slot))
  present = layout.furn_mask
  node_class, adj, pose_mask = map_graph(layout)
  target = layout.target_class[slot]
  landmark = layout.target_furn[slot]
  goal = jnp.zeros(n_pose + n_slot, bool).at[approach[landmark]].set(True)
  # The hidden model: P(target beside landmark j) ∝ rules[target, class_j] over the furniture present.
  w = jnp.where(present, rules[target, jnp.maximum(layout.furn_class, 0)], 0.0)
  p_slot = w / jnp.maximum(w.sum(), 1e-12)
  prior = jnp.zeros(n_pose + n_slot).at[approach].add(p_slot)
  return KeysTask(
    node_class=node_class, adj=adj, pose_mask=pose_mask, goal=goal, prior=prior, target=target, n_pose=n_pose
  )


def proxy_task(key: jax.Array, spec: SceneSpec, rules: jax.Array) -> KeysTask:
  """The keys paper's pre-training task: given a class, which pose nodes are connected to an instance of it?

  The query is a furniture class present in the house (its word vector plays y_target), so the labels need
  no placement model and no topology; `target` indexes furniture classes here.
  """
  k_layout, k_query = jax.random.split(key)
  layout = layout_lib.sample_layout(k_layout, spec, rules, geodesic=False)
  node_class, adj, pose_mask = map_graph(layout)
  present = jnp.zeros(spec.num_furniture).at[jnp.maximum(layout.furn_class, 0)].add(layout.furn_mask)
  query = layout_lib.categorical(k_query, present)
  goal = pose_mask & (adj * (node_class == query)[None, :]).any(-1)
  return KeysTask(
    node_class=node_class,
    adj=adj,
    pose_mask=pose_mask,
    goal=goal,
    prior=goal / goal.sum(),
    target=query.astype(jnp.int32),
    n_pose=layout.node_mask.shape[0],
  )


def sample_task(
  key: jax.Array,
  spec: SceneSpec,
  rules: jax.Array,
  targets: jax.Array | None = None,
  house: layout_lib.Layout | None = None,
) -> KeysTask:
  """A house under placement model `rules` (T, F) and its first target; objects placed afresh from `key`.

  `house` fixes the map (rooms, doors, furniture) — a training environment — else a new house is sampled.
  `targets` (T,) bool restricts the episode's target class (train / held-out splits) to those the house
  can host; a house that can host none of them (rare) keeps an unrestricted target.
  """
  if house is None:
    layout = layout_lib.sample_layout(key, spec, rules, geodesic=False, first_targets=targets)
  else:
    layout = layout_lib.place_objects(key, spec, house, rules, targets)
  return make_task(layout, 0, rules)


def rollout(key: jax.Array, logits: jax.Array, task: KeysTask, max_picks: int = MAX_PICKS):
  """Visits poses drawn from softmax(logits) without repeats, stopping at the first success.

  Sampling without replacement is a Gumbel top-k, so no sequential loop is needed. Returns the (K,) picked
  node ids, their (K,) log-probabilities under the successive renormalised softmax, the (K,) step mask
  (steps taken: up to and including the success), success and steps.
  """
  masked = jnp.where(task.pose_mask, logits, -jnp.inf)
  noisy = masked + jax.random.gumbel(key, masked.shape)
  _, picks = jax.lax.top_k(noisy, max_picks)  # (K,) in visiting order
  chosen = masked[picks]
  # log π(a_t | earlier picks) = logit_t − logsumexp(logits of the nodes not yet visited)
  removed = jnp.cumsum(jax.nn.one_hot(picks, masked.shape[0]), 0) - jax.nn.one_hot(picks, masked.shape[0])
  remaining = jnp.where(removed > 0, -jnp.inf, masked[None, :])
  log_probs = chosen - jax.nn.logsumexp(remaining, axis=-1)
  hit = task.goal[picks] & jnp.isfinite(chosen)
  first = jnp.argmax(hit)
  success = hit.any()
  steps = jnp.where(success, first + 1, max_picks)
  taken = jnp.arange(max_picks) < steps
  return picks, log_probs, taken, success, steps


def random_logits(task: KeysTask) -> jax.Array:
  """The random baseline: uniform over valid poses (never repeating, through rollout)."""
  return jnp.zeros(task.pose_mask.shape)


def oracle_logits(task: KeysTask) -> jax.Array:
  """The oracle: knows the hidden model and visits poses by decreasing probability of holding the target.

  Logits scaled so that the Gumbel noise of rollout only breaks ties.
  """
  return task.prior * 1e4


def random_success_expectation(task: KeysTask, max_picks: int = MAX_PICKS) -> jax.Array:
  """P(success) of uniform picks without repeats: 1 − C(n−g, K)/C(n, K) with n poses of which g are goals."""
  n = task.pose_mask.sum().astype(jnp.float32)
  g = (task.goal & task.pose_mask).sum().astype(jnp.float32)
  k = jnp.arange(max_picks, dtype=jnp.float32)
  miss = jnp.prod(jnp.where(k < n, (n - g - k) / (n - k), 1.0))
  return 1.0 - jnp.maximum(miss, 0.0)
