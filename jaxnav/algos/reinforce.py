"""REINFORCE (Williams 1992): ∇J = E[Σ_t ∇log π(a_t|s_t) v_t] with v_t the return from step t."""

import jax
import jax.numpy as jnp


def returns(rewards: jax.Array, mask: jax.Array, gamma: float) -> jax.Array:
  """(T,) discounted returns-to-go over the masked steps (one episode; vmap for batches)."""

  def back(carry, x):
    r, m = x
    g = jnp.where(m, r + gamma * carry, 0.0)
    return g, g

  _, out = jax.lax.scan(back, jnp.zeros(()), (rewards, mask), reverse=True)
  return out


def loss(log_probs: jax.Array, rewards: jax.Array, mask: jax.Array, gamma: float = 0.99, baseline=0.0):
  """(T,) one episode -> surrogate whose gradient is the REINFORCE estimate, and metrics."""
  v = returns(rewards, mask, gamma)
  surrogate = -jnp.sum(jnp.where(mask, log_probs * jax.lax.stop_gradient(v - baseline), 0.0))
  return surrogate, {"loss/reinforce": surrogate, "perf/return": v[0]}


def entropy(logits: jax.Array, mask: jax.Array) -> jax.Array:
  """() entropy of softmax(logits) over the `mask`ed actions; finite masking keeps its gradient NaN-free."""
  log_p = jax.nn.log_softmax(jnp.where(mask, logits, -1e9))
  return -jnp.sum(jnp.where(mask, jnp.exp(log_p) * log_p, 0.0))
