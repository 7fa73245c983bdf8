"""Layers as pure `(init, apply)` pairs over pytrees (jax.example_libraries.stax style): dense, MLP, GCN, LSTM."""

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp


class Layer(NamedTuple):
  init: Callable  # init(key, in_dim) -> params
  apply: Callable  # apply(params, x, ...) -> y


def glorot(key, shape, dtype=jnp.float32):
  """Glorot/Xavier uniform, as Kipf & Welling's GCN code initialises its weights."""
  limit = jnp.sqrt(6.0 / (shape[0] + shape[1]))
  return jax.random.uniform(key, shape, dtype, -limit, limit)


def dense(out_dim: int, bias: bool = True) -> Layer:
  """x @ W (+ b). x: (..., in) -> (..., out)."""

  def init(key, in_dim):
    params = {"w": glorot(key, (in_dim, out_dim))}
    if bias:
      params["b"] = jnp.zeros(out_dim)
    return params

  def apply(params, x):
    y = x @ params["w"]
    return y + params["b"] if bias else y

  return Layer(init, apply)


def mlp(sizes: tuple[int, ...], activation=jax.nn.relu, final_activation=None) -> Layer:
  """Dense layers of the given output sizes with `activation` between them (none after the last by default)."""
  layers = [dense(n) for n in sizes]

  def init(key, in_dim):
    params = []
    for layer, k, n_in in zip(layers, jax.random.split(key, len(layers)), (in_dim,) + tuple(sizes[:-1])):
      params.append(layer.init(k, n_in))
    return params

  def apply(params, x):
    for i, (layer, p) in enumerate(zip(layers, params)):
      x = layer.apply(p, x)
      last = i == len(layers) - 1
      act = final_activation if last else activation
      if act is not None:
        x = act(x)
    return x

  return Layer(init, apply)


def gcn_norm(adj: jax.Array) -> jax.Array:
  """D^-1/2 (A + I) D^-1/2 with D the degree of A + I (Kipf & Welling). adj: (..., N, N) -> (..., N, N)."""
  a_hat = adj + jnp.eye(adj.shape[-1], dtype=adj.dtype)
  d_inv_sqrt = jax.lax.rsqrt(a_hat.sum(-1))  # >= 1 thanks to the self-loop: never a division by zero
  return d_inv_sqrt[..., :, None] * a_hat * d_inv_sqrt[..., None, :]


def gcn(out_dim: int, activation=jax.nn.relu) -> Layer:
  """One graph convolution act(Â X Θ), glorot init, no bias (tkipf/gcn). x: (..., N, in), Â: (..., N, N).

  Multiplies X Θ first when that shrinks the features, so Â meets the narrower matrix.
  """

  def init(key, in_dim):
    return {"w": glorot(key, (in_dim, out_dim))}

  def apply(params, x, adj_norm):
    w = params["w"]
    y = adj_norm @ (x @ w) if w.shape[1] <= w.shape[0] else (adj_norm @ x) @ w
    return activation(y) if activation is not None else y

  return Layer(init, apply)


def lstm(hidden: int) -> Layer:
  """An LSTM cell (PyTorch's gate order i, f, g, o; the forget gate's bias starts at 1 so memory is kept early).
  apply(params, (h, c), x) -> (h, c); h, c: (..., hidden), x: (..., in)."""

  def init(key, in_dim):
    k_x, k_h = jax.random.split(key)
    return {
      "wx": glorot(k_x, (in_dim, 4 * hidden)),
      "wh": glorot(k_h, (hidden, 4 * hidden)),
      "b": jnp.zeros(4 * hidden).at[hidden : 2 * hidden].set(1.0),
    }

  def apply(params, carry, x):
    return lstm_recur(params, carry, lstm_input(params, x))

  return Layer(init, apply)


def lstm_input(params, x):
  """The input's share of an LSTM's four gates, x W_x + b: (..., in) -> (..., 4 hidden). Over a whole sequence it
  is one batched matmul outside the recurrence (only h W_h must be computed step by step)."""
  return x @ params["wx"] + params["b"]


def lstm_recur(params, carry, gates_in):
  """One LSTM step from the input's share of the gates (`lstm_input`): (h, c) -> (h, c)."""
  h, c = carry
  i, f, g, o = jnp.split(gates_in + h @ params["wh"], 4, axis=-1)
  c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
  return jax.nn.sigmoid(o) * jnp.tanh(c), c
