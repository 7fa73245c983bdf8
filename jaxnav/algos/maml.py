"""MAML (Finn et al. 2017) over parameter pytrees: inner SGD steps on any loss, an outer step through them.

`loss(params, batch) -> (loss, metrics)` is all it needs. A "batch" is whatever the loss takes: data points for
regression, or a PRNG key (plus task data) from which a policy-gradient loss samples its own trajectories, so
RL inner loops sample inside the loop with the adapted parameters. Meta-parameters are {"params": θ, "lr": α},
α a scalar, one per leaf (distil-adapt's α per parameter set) or one per element (Meta-SGD) — see `inner_lr`.
Everything is a pure function; a meta-batch of tasks is one `jax.vmap`, a grid of hyper-parameters another.
"""

from typing import Callable

import jax
import jax.numpy as jnp

tmap = jax.tree_util.tree_map


def inner_lr(params, alpha: float, per: str = "global"):
  """The inner learning rate α: "global" (a scalar), "leaf" (a scalar per parameter array) or "element"."""
  dtype = jax.tree_util.tree_leaves(params)[0].dtype
  if per == "global":
    return jnp.asarray(alpha, dtype)
  if per == "leaf":
    return tmap(lambda p: jnp.asarray(alpha, p.dtype), params)
  if per == "element":
    return tmap(lambda p: jnp.full(p.shape, alpha, p.dtype), params)
  raise ValueError(f"inner_lr: per must be global, leaf or element, got {per!r}")


def _per_leaf(lr, params):
  """α as a pytree shaped like params (a scalar α is shared by every leaf)."""
  return lr if jax.tree_util.tree_structure(lr) == jax.tree_util.tree_structure(params) else tmap(lambda _: lr, params)


def sgd_step(loss: Callable, params, lr, batch, *, first_order: bool = False, mask=None):
  """One inner SGD step θ ← θ − α ⊙ ∇loss(θ, batch): (θ', {"loss", **metrics} measured before it). `lr` is α (a
  scalar or a pytree like params); `first_order` makes the gradient a constant to an outer derivative; `mask`
  (a pytree of Python bools like params) keeps the leaves marked False."""
  (value, metrics), grads = jax.value_and_grad(loss, has_aux=True)(params, batch)
  if first_order:
    grads = jax.lax.stop_gradient(grads)
  adapts = tmap(lambda _: True, params) if mask is None else mask
  params = tmap(lambda x, g, a, m: x - a * g if m else x, params, grads, _per_leaf(lr, params), adapts)
  return params, {"loss": value, **metrics}


def adapt(loss: Callable, params, lr, batches, *, first_order: bool = False, mask=None):
  """k inner SGD steps (`sgd_step`), one per entry of `batches` (leading axis k).

  `first_order` drops the second-order terms (FOMAML: the inner gradients are constants to the outer step).
  `mask` is a pytree of Python bools like params: leaves marked False are not adapted. Returns the adapted
  parameters and the (k, ...) metrics of each step, measured before it.
  """
  return jax.lax.scan(
    lambda p, batch: sgd_step(loss, p, lr, batch, first_order=first_order, mask=mask), params, batches
  )


def task_loss(loss: Callable, meta_params, train_batches, val_batch, *, first_order: bool = False, mask=None):
  """One task's MAML objective: loss(adapt(θ, α, train_batches), val_batch), with inner and outer metrics."""
  adapted, inner = adapt(
    loss, meta_params["params"], meta_params["lr"], train_batches, first_order=first_order, mask=mask
  )
  value, outer = loss(adapted, val_batch)
  return value, {"inner": inner, "outer": {"loss": value, **outer}}


def meta_loss(
  loss: Callable,
  meta_params,
  train_batches,
  val_batches,
  *,
  first_order: bool = False,
  mask=None,
  learn_lr: bool = False,
):
  """The mean of task_loss over a meta-batch (leading axis B of train_batches (B, k, ...) and val_batches (B, ...))."""
  if not learn_lr:
    meta_params = {**meta_params, "lr": jax.lax.stop_gradient(meta_params["lr"])}
  values, metrics = jax.vmap(lambda t, v: task_loss(loss, meta_params, t, v, first_order=first_order, mask=mask))(
    train_batches, val_batches
  )
  return values.mean(), metrics


def make_meta_update(loss: Callable, opt, *, first_order: bool = False, mask=None, learn_lr: bool = False):
  """update(meta_params, opt_state, train_batches, val_batches) -> (meta_params, opt_state, metrics): one outer step
  of `opt` (an optim.Optimizer over the meta-parameters) on the meta-batch's mean post-adaptation loss."""

  def update(meta_params, opt_state, train_batches, val_batches):
    grads, metrics = jax.grad(
      lambda mp: meta_loss(loss, mp, train_batches, val_batches, first_order=first_order, mask=mask, learn_lr=learn_lr),
      has_aux=True,
    )(meta_params)
    meta_params, opt_state = opt.update(grads, opt_state, meta_params)
    return meta_params, opt_state, metrics

  return update
