"""The keys paper's graph-level task: map structure, sampling without repeats, baselines, policy and REINFORCE."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import semantics
from jaxnav.algos import reinforce
from jaxnav.tasks.keys import env, policy

N_TASKS = 2000


@pytest.fixture(scope="module")
def tasks(spec):
  rules = jnp.asarray(spec.ruleset("keys"), jnp.float32)
  return jax.jit(jax.vmap(lambda k: env.sample_task(k, spec, rules)))(jax.random.split(jax.random.key(0), N_TASKS))


def evaluate(tasks, logits_fn, seed=1):
  out = jax.jit(jax.vmap(lambda k, t: env.rollout(k, logits_fn(t), t)))(
    jax.random.split(jax.random.key(seed), N_TASKS), tasks
  )
  return np.asarray(out[3]), np.asarray(out[4]), out


def test_map_structure(tasks):
  t = jax.tree_util.tree_map(lambda x: np.asarray(x[0]), tasks)
  assert (t.adj == t.adj.T).all() and (np.diag(t.adj) == 0).all()
  landmarks = t.node_class >= 0
  assert landmarks.any() and not (t.pose_mask & landmarks).any()
  # each landmark hangs off exactly one pose (its approach pose); the goal is a valid pose next to the target's landmark
  assert (t.adj[landmarks][:, ~landmarks].sum(1) == 1).all()
  assert t.goal.sum() == 1 and t.pose_mask[t.goal].all()
  np.testing.assert_allclose(t.prior.sum(), 1.0, rtol=1e-5)


def test_random_baseline_matches_analytic_expectation(tasks):
  success, _, out = evaluate(tasks, env.random_logits)
  expected = float(jax.vmap(env.random_success_expectation)(tasks).mean())
  assert abs(success.mean() - expected) < 0.02
  picks = np.asarray(out[0])
  assert all(len(set(row)) == len(row) for row in picks[:200])  # never repeats a pose


def test_oracle_finds_nearly_everything(tasks):
  success, steps, _ = evaluate(tasks, env.oracle_logits)
  assert success.mean() >= 0.95 and steps[success].mean() < 4


def test_rollout_log_probs_are_sequential_softmax(tasks):
  t = jax.tree_util.tree_map(lambda x: x[3], tasks)
  logits = jax.random.normal(jax.random.key(5), t.pose_mask.shape)
  picks, log_probs, taken, success, steps = env.rollout(jax.random.key(6), logits, t)
  masked = np.where(np.asarray(t.pose_mask), np.asarray(logits, np.float64), -np.inf)
  for p, lp in zip(np.asarray(picks), np.asarray(log_probs)):
    ref = masked[p] - np.log(np.exp(masked[np.isfinite(masked)]).sum())
    np.testing.assert_allclose(lp, ref, rtol=1e-4)
    masked[p] = -np.inf
  assert int(steps) == (int(np.argmax(np.asarray(t.goal)[np.asarray(picks)])) + 1 if bool(success) else 10)
  assert int(np.asarray(taken).sum()) == int(steps)


def test_policy_shapes_and_landmark_logits(spec, tasks):
  fv, tv = map(jnp.asarray, semantics.class_vectors(spec))
  params = policy.init(jax.random.key(0), fv.shape[1])
  assert params["theta_t"].shape == (64, fv.shape[1])
  t = jax.tree_util.tree_map(lambda x: x[0], tasks)
  logits = np.asarray(policy.logits(params, t, fv, tv))
  landmarks = np.asarray(t.node_class) >= 0
  assert logits.shape == landmarks.shape and (logits[landmarks] == policy.LANDMARK_LOGIT).all()
  assert np.isfinite(logits).all()


def test_reinforce_returns_and_gradient_sign():
  r = jnp.array([0.0, 0.0, 1.0, 5.0])
  m = jnp.array([True, True, True, False])
  np.testing.assert_allclose(reinforce.returns(r, m, 0.5), [0.25, 0.5, 1.0, 0.0])
  # a rewarded action's log-probability goes up under gradient descent on the surrogate
  grad = jax.grad(lambda lp: reinforce.loss(lp, r, m, gamma=0.0)[0])(jnp.zeros(4))
  np.testing.assert_allclose(grad, [0.0, 0.0, -1.0, 0.0])


def test_proxy_task_labels_poses_next_to_the_query_class(spec):
  rules = jnp.asarray(spec.ruleset("keys"), jnp.float32)
  t = jax.tree_util.tree_map(np.asarray, jax.jit(lambda k: env.proxy_task(k, spec, rules))(jax.random.key(2)))
  landmarks_of_query = np.flatnonzero(t.node_class == t.target)
  assert landmarks_of_query.size >= 1
  expected = t.pose_mask & (t.adj[:, landmarks_of_query] > 0).any(1)
  np.testing.assert_array_equal(t.goal, expected)
  assert t.goal.sum() == landmarks_of_query.size  # one approach pose per landmark


def test_split_targets_are_respected(spec):
  """Episodes of a split only ever target its classes (held-out targets never leak into training)."""
  rules = jnp.asarray(spec.ruleset("keys"), jnp.float32)
  held = jnp.asarray(np.isin(spec.target_names, ("spoon", "juice", "socks", "keys")))
  for split in (held, ~held):
    t = jax.jit(jax.vmap(lambda k: env.sample_task(k, spec, rules, split)))(jax.random.split(jax.random.key(2), 500))
    assert np.asarray(split)[np.asarray(t.target)].mean() >= 0.98  # the rest: houses hosting none of them


def test_entropy_bonus_matches_formula():
  logits, mask = jnp.array([1.0, 2.0, 0.5, 7.0]), jnp.array([True, True, True, False])
  p = np.exp([1.0, 2.0, 0.5]) / np.exp([1.0, 2.0, 0.5]).sum()
  np.testing.assert_allclose(reinforce.entropy(logits, mask), -(p * np.log(p)).sum(), rtol=1e-5)
  assert jnp.isfinite(jax.grad(reinforce.entropy)(logits, mask)).all()


def test_policy_is_the_keys_papers_gcn_formula(spec, tasks):
  """the policy computes only what it needs; the logits equal the full ReLU(gcn_norm(A) Y Θ) + head in numpy."""
  fv, tv = semantics.class_vectors(spec)
  params = policy.init(jax.random.key(3), fv.shape[1])
  for i in range(3):
    t = jax.tree_util.tree_map(lambda x: x[i], tasks)
    adj, node_class = np.asarray(t.adj, np.float64), np.asarray(t.node_class)
    y = np.where(node_class[:, None] >= 0, fv[np.maximum(node_class, 0)], 0.0)  # pose nodes: feature 0
    a_hat = adj + np.eye(len(adj))
    d = 1 / np.sqrt(a_hat.sum(1))
    theta = np.asarray(params["theta_t"], np.float64).T
    z = np.maximum((d[:, None] * a_hat * d[None, :]) @ y @ theta, 0)
    z_t = np.maximum(tv[int(t.target)] @ theta, 0)
    h = np.concatenate([z, np.tile(z_t, (len(z), 1))], 1)
    f1 = params["f1"]
    layers = [{"w": np.concatenate([f1["w_z"], f1["w_t"]]), "b": f1["b"]}, *params["head"]]
    for layer, last in zip(layers, (False, False, True)):
      h = h @ np.asarray(layer["w"]) + np.asarray(layer["b"])
      h = h if last else np.maximum(h, 0)
    expected = np.where(np.arange(len(adj)) >= t.n_pose, policy.LANDMARK_LOGIT, h[:, 0])
    np.testing.assert_allclose(
      np.asarray(policy.logits(params, t, jnp.asarray(fv), jnp.asarray(tv))), expected, rtol=1e-4, atol=1e-5
    )
