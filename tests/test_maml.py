"""MAML: meta-gradients against finite differences (second and first order), masks, learned α, the sinusoid check."""

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np

from jaxnav import nn
from jaxnav.algos import maml
from jaxnav.bench import sinusoid

NET = nn.mlp((5, 1), activation=jnp.tanh)  # smooth, so second-order terms are non-zero and finite differences clean


def _loss(params, batch):
  x, y = batch
  return jnp.mean((NET.apply(params, x) - y) ** 2), {}


def _problem(dtype=jnp.float64):
  rng = np.random.default_rng(0)
  params = jax.tree_util.tree_map(lambda p: jnp.asarray(p, dtype), NET.init(jax.random.key(0), 2))
  x = rng.normal(size=(2, 3, 6, 2))  # (tasks, inner steps + 1, points, features)
  batches = (jnp.asarray(x, dtype), jnp.asarray(np.sin(x.sum(-1, keepdims=True)), dtype))
  train = jax.tree_util.tree_map(lambda b: b[:, :2], batches)  # two inner steps
  val = jax.tree_util.tree_map(lambda b: b[:, 2], batches)
  return params, train, val


def _fd_grad(f, tree, eps=1e-6):
  """Central finite differences of scalar f over every element of a pytree (float64)."""
  flat, unravel = jax.flatten_util.ravel_pytree(tree)
  out = np.zeros(flat.size)
  for i in range(flat.size):
    step = np.zeros(flat.size)
    step[i] = eps
    out[i] = (f(unravel(flat + step)) - f(unravel(flat - step))) / (2 * eps)
  return unravel(jnp.asarray(out))


def test_second_order_meta_gradient_matches_finite_differences():
  with jax.enable_x64(True):
    params, train, val = _problem()
    meta = {"params": params, "lr": maml.inner_lr(params, 0.3, per="leaf")}
    f = jax.jit(lambda mp: maml.meta_loss(_loss, mp, train, val, learn_lr=True)[0])
    analytic = jax.grad(f)(meta)
    numeric = _fd_grad(f, meta)
    for a, n in zip(jax.tree_util.tree_leaves(analytic), jax.tree_util.tree_leaves(numeric)):
      np.testing.assert_allclose(a, n, rtol=1e-5, atol=1e-8)
    # the second-order terms matter here: the first-order gradient differs
    first = jax.grad(lambda mp: maml.meta_loss(_loss, mp, train, val, first_order=True)[0])(meta)
    gap = max(
      float(jnp.abs(a - b).max())
      for a, b in zip(jax.tree_util.tree_leaves(first["params"]), jax.tree_util.tree_leaves(analytic["params"]))
    )
    assert gap > 1e-3


def test_first_order_meta_gradient_is_the_gradient_at_the_adapted_parameters():
  with jax.enable_x64(True):
    params, train, val = _problem()
    meta = {"params": params, "lr": jnp.float64(0.3)}
    grads = jax.grad(lambda mp: maml.meta_loss(_loss, mp, train, val, first_order=True)[0])(meta)
    assert float(grads["lr"]) == 0.0  # α not learned by default
    per_task = []
    for t in range(2):
      one = jax.tree_util.tree_map(lambda b: b[t], train)
      adapted, _ = maml.adapt(_loss, params, 0.3, one)
      per_task.append(_fd_grad(lambda p: float(_loss(p, jax.tree_util.tree_map(lambda b: b[t], val))[0]), adapted))
    expected = jax.tree_util.tree_map(lambda a, b: (a + b) / 2, *per_task)
    for a, n in zip(jax.tree_util.tree_leaves(grads["params"]), jax.tree_util.tree_leaves(expected)):
      np.testing.assert_allclose(a, n, rtol=1e-5, atol=1e-8)


def test_adapt_is_sgd_and_masked_leaves_stay_fixed():
  params, train, _ = _problem(jnp.float32)
  one = jax.tree_util.tree_map(lambda b: b[0, :1], train)
  grads = jax.grad(lambda p: _loss(p, jax.tree_util.tree_map(lambda b: b[0], one))[0])(params)
  mask = [{"w": True, "b": False}, {"w": True, "b": True}]
  adapted, metrics = maml.adapt(_loss, params, 0.1, one, mask=mask)
  assert metrics["loss"].shape == (1,)
  np.testing.assert_allclose(adapted[0]["w"], params[0]["w"] - 0.1 * grads[0]["w"], rtol=1e-5, atol=1e-7)
  np.testing.assert_array_equal(adapted[0]["b"], params[0]["b"])
  np.testing.assert_allclose(adapted[1]["b"], params[1]["b"] - 0.1 * grads[1]["b"], rtol=1e-5, atol=1e-7)
  # Meta-SGD's per-element α equal to the scalar gives the same step
  per_element, _ = maml.adapt(_loss, params, maml.inner_lr(params, 0.1, per="element"), one, mask=mask)
  for a, b in zip(jax.tree_util.tree_leaves(per_element), jax.tree_util.tree_leaves(adapted)):
    np.testing.assert_allclose(a, b, rtol=1e-6)


def test_sinusoid_small_budget_maml_beats_pretraining():
  cfg = sinusoid.SinusoidConfig(iterations=1500, eval_tasks=200)
  scores = {}
  for method in ("maml", "pretrained"):
    params, curve = jax.jit(sinusoid.make_train(cfg, method))(jax.random.key(0))
    assert curve.shape == (1500,) and float(curve[-100:].mean()) < float(curve[:100].mean())
    scores[method] = float(sinusoid.evaluate(params, jax.random.key(1), cfg, cfg.inner_lr).mean())
  assert scores["maml"] < 1.5 and scores["maml"] * 2 < scores["pretrained"], scores
