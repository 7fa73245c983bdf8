"""Optimizers as pure `(init, update)` pairs over parameter pytrees, and global-norm clipping. No optax.

`update(grads, state, params) -> (new_params, new_state)`. Hyper-parameters may be traced arrays, so a grid of
learning rates is one `jax.vmap` over the function that builds the optimizer.
"""

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

tmap = jax.tree_util.tree_map


class Optimizer(NamedTuple):
  init: Callable  # init(params) -> state
  update: Callable  # update(grads, state, params) -> (params, state)


def global_norm(tree) -> jax.Array:
  return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree_util.tree_leaves(tree)))


def clip_by_global_norm(grads, max_norm: float):
  """Scales the whole gradient pytree so its global L2 norm is at most max_norm (direction kept)."""
  norm = global_norm(grads)
  scale = jnp.minimum(1.0, max_norm / jnp.maximum(norm, 1e-12))
  return tmap(lambda g: g * scale, grads)


def sgd(lr, momentum: float = 0.0) -> Optimizer:
  """θ ← θ − lr·v, v ← momentum·v + g (PyTorch's convention; momentum 0 is plain SGD)."""

  def init(params):
    return {"velocity": tmap(jnp.zeros_like, params)}

  def update(grads, state, params):
    velocity = tmap(lambda v, g: momentum * v + g, state["velocity"], grads)
    return tmap(lambda p, v: p - lr * v, params, velocity), {"velocity": velocity}

  return Optimizer(init, update)


def adam(lr, b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8, amsgrad: bool = False) -> Optimizer:
  """Adam (Kingma & Ba 2015) with bias correction; `amsgrad` keeps the running maximum of v (SAVN uses it). `lr`: a
  number, or a schedule lr(step) of the step about to be taken (1, 2, ...)."""

  def init(params):
    zeros = tmap(jnp.zeros_like, params)
    state = {"count": jnp.zeros((), jnp.int32), "m": zeros, "v": zeros}
    return {**state, "v_max": zeros} if amsgrad else state  # no dead copy of v to carry and checkpoint

  def update(grads, state, params):
    count = state["count"] + 1
    m = tmap(lambda m, g: b1 * m + (1 - b1) * g, state["m"], grads)
    v = tmap(lambda v, g: b2 * v + (1 - b2) * g * g, state["v"], grads)
    new = {"count": count, "m": m, "v": v}
    if amsgrad:
      new["v_max"] = tmap(jnp.maximum, state["v_max"], v)
    t = count.astype(jnp.float32)
    m_scale, v_scale = 1 / (1 - b1**t), 1 / (1 - b2**t)
    second = new["v_max"] if amsgrad else v
    rate = lr(count) if callable(lr) else lr
    params = tmap(lambda p, m, v: p - rate * (m * m_scale) / (jnp.sqrt(v * v_scale) + eps), params, m, second)
    return params, new

  return Optimizer(init, update)


def rmsprop(lr, decay: float = 0.99, eps: float = 1e-8) -> Optimizer:
  """θ ← θ − lr·g / (sqrt(s) + eps), s ← decay·s + (1 − decay)·g² (PyTorch's defaults)."""

  def init(params):
    return {"square": tmap(jnp.zeros_like, params)}

  def update(grads, state, params):
    square = tmap(lambda s, g: decay * s + (1 - decay) * g * g, state["square"], grads)
    return tmap(lambda p, g, s: p - lr * g / (jnp.sqrt(s) + eps), params, grads, square), {"square": square}

  return Optimizer(init, update)


def clipped(opt: Optimizer, max_norm: float) -> Optimizer:
  """`opt` applied to gradients clipped to a global norm of max_norm."""
  return Optimizer(
    opt.init, lambda grads, state, params: opt.update(clip_by_global_norm(grads, max_norm), state, params)
  )


def step(loss: Callable, opt: Optimizer) -> Callable:
  """One gradient step: step(params, state, *batch) -> (params, state, aux) for `loss(params, *batch) -> (value,
  aux)`. The one update every trainer (REINFORCE, MAML's plain agent, pre-training, regression) is built from."""

  def update(params, state, *batch):
    grads, aux = jax.grad(loss, has_aux=True)(params, *batch)
    params, state = opt.update(grads, state, params)
    return params, state, aux

  return update
