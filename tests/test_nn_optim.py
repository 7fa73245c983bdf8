"""Layers and optimizers against independent numpy formulas."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import nn, optim


def np_gcn_norm(a):
  a_hat = a + np.eye(len(a))
  d = np.diag(1 / np.sqrt(a_hat.sum(1)))
  return d @ a_hat @ d


def test_gcn_norm_matches_formula_batched():
  rng = np.random.default_rng(0)
  adj = (rng.random((3, 7, 7)) < 0.3).astype(np.float32)
  adj = np.maximum(adj, adj.transpose(0, 2, 1))
  adj[0] = 0  # an edgeless graph: only self-loops
  out = np.asarray(nn.gcn_norm(jnp.asarray(adj)))
  for i in range(3):
    np.testing.assert_allclose(out[i], np_gcn_norm(adj[i]), rtol=1e-5)
  np.testing.assert_allclose(out[0], np.eye(7))


def test_gcn_layer_and_mlp_match_numpy():
  rng = np.random.default_rng(1)
  x = rng.normal(size=(2, 5, 300)).astype(np.float32)
  adj = (rng.random((2, 5, 5)) < 0.5).astype(np.float32)
  adj = np.maximum(adj, adj.transpose(0, 2, 1))
  layer = nn.gcn(64)
  params = layer.init(jax.random.key(0), 300)
  assert params["w"].shape == (300, 64)
  y = np.asarray(layer.apply(params, jnp.asarray(x), nn.gcn_norm(jnp.asarray(adj))))
  w = np.asarray(params["w"])
  for i in range(2):
    np.testing.assert_allclose(y[i], np.maximum(np_gcn_norm(adj[i]) @ x[i] @ w, 0), rtol=2e-4, atol=1e-5)
  head = nn.mlp((64, 32, 1))
  hp = head.init(jax.random.key(1), 128)
  z = rng.normal(size=(4, 128)).astype(np.float32)
  ref = z
  for i, p in enumerate(hp):
    ref = ref @ np.asarray(p["w"]) + np.asarray(p["b"])
    ref = np.maximum(ref, 0) if i < 2 else ref
  np.testing.assert_allclose(np.asarray(head.apply(hp, jnp.asarray(z))), ref, rtol=1e-4, atol=1e-5)


def run(opt, grads_seq, params):
  state = opt.init(params)
  for g in grads_seq:
    params, state = opt.update(g, state, params)
  return params


def test_sgd_momentum_closed_form():
  p = {"a": jnp.array([1.0, 2.0])}
  gs = [{"a": jnp.array([1.0, -1.0])}, {"a": jnp.array([0.5, 0.5])}]
  out = run(optim.sgd(0.1, momentum=0.9), gs, p)
  v1 = np.array([1.0, -1.0])
  v2 = 0.9 * v1 + np.array([0.5, 0.5])
  np.testing.assert_allclose(out["a"], np.array([1.0, 2.0]) - 0.1 * v1 - 0.1 * v2, rtol=1e-6)


def test_adam_and_rmsprop_match_numpy():
  rng = np.random.default_rng(2)
  p0 = rng.normal(size=(3,))
  gs = [rng.normal(size=(3,)) for _ in range(4)]
  lr, b1, b2, eps = 1e-2, 0.9, 0.999, 1e-8
  p, m, v = p0.copy(), np.zeros(3), np.zeros(3)
  for t, g in enumerate(gs, 1):
    m = b1 * m + (1 - b1) * g
    v = b2 * v + (1 - b2) * g * g
    p = p - lr * (m / (1 - b1**t)) / (np.sqrt(v / (1 - b2**t)) + eps)
  out = run(optim.adam(lr), [jnp.asarray(g, jnp.float32) for g in gs], jnp.asarray(p0, jnp.float32))
  np.testing.assert_allclose(out, p, rtol=1e-5)
  p, s = p0.copy(), np.zeros(3)
  for g in gs:
    s = 0.99 * s + 0.01 * g * g
    p = p - lr * g / (np.sqrt(s) + 1e-8)
  out = run(optim.rmsprop(lr), [jnp.asarray(g, jnp.float32) for g in gs], jnp.asarray(p0, jnp.float32))
  np.testing.assert_allclose(out, p, rtol=1e-5)
  # amsgrad never uses a smaller second moment than the running maximum
  ams = run(optim.adam(lr, amsgrad=True), [jnp.asarray(g, jnp.float32) for g in gs], jnp.asarray(p0, jnp.float32))
  assert np.isfinite(np.asarray(ams)).all() and not np.allclose(ams, p0)


def test_clip_by_global_norm():
  g = {"a": jnp.array([3.0, 0.0]), "b": jnp.array([[0.0, 4.0]])}  # global norm 5
  c = optim.clip_by_global_norm(g, 1.0)
  assert float(optim.global_norm(c)) == np.float32(1.0)
  np.testing.assert_allclose(c["a"], [0.6, 0.0], rtol=1e-6)
  same = optim.clip_by_global_norm(g, 10.0)
  np.testing.assert_allclose(same["b"], g["b"])
  p = {"a": jnp.zeros(2), "b": jnp.zeros((1, 2))}
  out = run(optim.clipped(optim.sgd(1.0), 1.0), [g], p)
  np.testing.assert_allclose(out["b"], [[0.0, -0.8]], rtol=1e-6)


def test_adam_learns_a_regression_and_lr_grid_vmaps():
  x = jnp.linspace(-1, 1, 32)[:, None]
  y = 3 * x - 1
  net = nn.mlp((16, 1))

  def fit(lr):
    params = net.init(jax.random.key(0), 1)
    opt = optim.adam(lr)
    loss = lambda p: jnp.mean((net.apply(p, x) - y) ** 2)

    def step(carry, _):
      p, s = carry
      p, s = opt.update(jax.grad(loss)(p), s, p)
      return (p, s), None

    (params, _), _ = jax.lax.scan(step, (params, opt.init(params)), None, length=300)
    return loss(params)

  losses = jax.jit(jax.vmap(fit))(jnp.array([1e-4, 1e-2, 3e-2]))
  assert losses[1] < 0.01 and losses[2] < 0.01 and losses[0] > losses[1]


def test_adam_follows_a_learning_rate_schedule():
  """A schedule lr(step) is read at the step about to be taken: Adam's first step moves each parameter by lr(1)
  (its normalised step is 1), and a schedule at 0 leaves them where they are."""
  params, grads = {"w": jnp.ones(3)}, {"w": jnp.array([0.5, -2.0, 1.0])}
  opt = optim.adam(lambda step: 0.1 / step)
  moved, state = opt.update(grads, opt.init(params), params)
  np.testing.assert_allclose(moved["w"], 1.0 - 0.1 * np.sign(grads["w"]), rtol=1e-5)
  still = optim.adam(lambda step: 0.0 * step)
  np.testing.assert_allclose(still.update(grads, still.init(params), params)[0]["w"], params["w"])
