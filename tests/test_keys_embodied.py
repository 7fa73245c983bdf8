"""The embodied check: the MJX robot drives the picked poses; path lengths and SPL behave as they must."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.tasks.keys import embodied as keys_embodied
from jaxnav.tasks.keys import env

EPISODES = 12


@pytest.fixture(scope="module")
def runs(spec):
  rules = jnp.asarray(spec.ruleset("keys"), jnp.float32)
  targets = jnp.ones(spec.num_targets, bool)

  def logits_fn(policy, task):
    return jnp.where(policy == 1, env.oracle_logits(task), env.random_logits(task))

  embodied = jax.jit(jax.vmap(keys_embodied.make_embodied(spec, logits_fn), in_axes=(0, None, None, None)))
  ks = jax.random.split(jax.random.key(0), EPISODES)
  return {
    name: jax.tree_util.tree_map(np.asarray, embodied(ks, jnp.int32(i), rules, targets))
    for i, name in enumerate(("random", "oracle"))
  }


def test_robot_reaches_every_pick_and_paths_are_physical(runs):
  for m in runs.values():
    assert m["reached"].all()  # every pick sequence was driven to its end within the step budget
    assert (m["success"] == m["graph_success"]).all()
    found = m["success"]
    assert (m["path_m"][found] >= m["optimal_m"][found] - 0.3).all()  # within the waypoint tolerance
    assert ((m["spl"] > 0) == found).all() and (m["spl"] <= 1).all()


def test_oracle_drives_shorter_than_random(runs):
  assert runs["oracle"]["success"].all()
  assert runs["oracle"]["spl"].mean() > runs["random"]["spl"].mean() + 0.2
  assert runs["oracle"]["path_m"].mean() < runs["random"]["path_m"][runs["random"]["success"]].mean()


def test_next_hop_follows_shortest_paths():
  adj = jnp.array([[0, 1, 1, 0], [1, 0, 0, 1], [1, 0, 0, 1], [0, 1, 1, 0]], bool)
  dist = jnp.array([[0, 1, 3, 2], [1, 0, 4, 1], [3, 4, 0, 3], [2, 1, 3, 0]], jnp.float32)
  assert int(keys_embodied.next_hop(adj, dist, jnp.int32(0), jnp.int32(3))) == 1
  assert int(keys_embodied.next_hop(adj, dist, jnp.int32(3), jnp.int32(3))) == 3
