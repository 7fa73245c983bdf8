"""Actor-critic objectives over n-step rollouts: GAE (Schulman et al. 2016), A2C's loss (A3C made synchronous,
Mnih et al. 2016) and PPO's clipped surrogate (Schulman et al. 2017). Time-major arrays: (T, B)."""

import jax
import jax.numpy as jnp


def gae(rewards, values, dones, last_value, gamma: float, lam: float, truncated=None, final_values=None):
  """(advantages, returns), each (T, B): Â_t = Σ_k (γλ)^k δ_{t+k}, δ_t = r_t + γ V_{t+1} (1 − d_t) − V_t, where
  `dones[t]` says the episode ended at step t (its next value is the following episode's: not bootstrapped).
  Where `truncated[t]` (a time-limit cut-off, also in `dones`) the episode did not end: its return continues with
  `final_values[t]`, the value of its last observation (Pardo et al. 2018's partial-episode bootstrapping; brax's
  compute_gae masks such a step out instead), and the advantage still stops at the episode's edge. rewards,
  values, dones, truncated, final_values: (T, B); last_value: (B,) the value after the last step."""
  next_values = jnp.concatenate([values[1:], last_value[None]], 0)
  keep = 1.0 - dones.astype(values.dtype)  # the advantage runs on into the next step
  boot = keep
  if truncated is not None:
    next_values = jnp.where(truncated, final_values, next_values)
    boot = jnp.maximum(keep, truncated.astype(values.dtype))
  deltas = rewards + gamma * next_values * boot - values

  def back(carry, x):
    delta, k = x
    carry = delta + gamma * lam * k * carry
    return carry, carry

  _, advantages = jax.lax.scan(back, jnp.zeros_like(last_value), (deltas, keep), reverse=True)
  return advantages, advantages + values


def entropy(logits):
  """(...,) entropy of softmax(logits) over the last axis."""
  log_p = jax.nn.log_softmax(logits)
  return -jnp.sum(jnp.exp(log_p) * log_p, -1)


def log_prob(logits, actions):
  """(...,) log π(a) of integer actions under softmax(logits)."""
  return jnp.take_along_axis(jax.nn.log_softmax(logits), actions[..., None], -1)[..., 0]


def a2c_loss(
  logits, values, actions, advantages, returns, value_coef: float, entropy_coef: float, mask=None, normalise=False
):
  """A3C's objective on a batch of steps (any shape, logits (..., A)): −log π(a) Â − β H(π) + c (R − V)² / 2.
  Â and R are constants (computed from the rollout's values); `mask` (bool, like actions) keeps only its steps in
  the means (episodes of unequal length in a fixed-length batch); Â normalised over them when `normalise`.
  Returns (loss, metrics)."""
  if mask is None:
    mean = jnp.mean
  else:
    weights = mask.astype(values.dtype)
    mean = lambda x: jnp.sum(weights * x) / jnp.maximum(jnp.sum(weights), 1.0)  # noqa: E731
  if normalise:
    centred = advantages - mean(advantages)
    advantages = centred / (jnp.sqrt(mean(jnp.square(centred))) + 1e-8)
  policy = -mean(log_prob(logits, actions) * advantages)
  value = 0.5 * mean(jnp.square(returns - values))
  ent = mean(entropy(logits))
  return policy + value_coef * value - entropy_coef * ent, {"policy_loss": policy, "value_loss": value, "entropy": ent}


def ppo_loss(
  logits,
  values,
  actions,
  old_log_probs,
  old_values,
  advantages,
  returns,
  clip: float,
  value_coef: float,
  entropy_coef: float,
  normalise: bool = True,
):
  """PPO's clipped surrogate with a clipped value loss (as openai/baselines and cleanrl):
  −min(ρ Â, clip(ρ, 1 ± ε) Â) + c max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²) / 2 − β H, ρ = π/π_old;
  Â normalised over the minibatch when `normalise`. Returns (loss, metrics)."""
  if normalise:
    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
  ratio = jnp.exp(log_prob(logits, actions) - old_log_probs)
  policy = -jnp.mean(jnp.minimum(ratio * advantages, jnp.clip(ratio, 1 - clip, 1 + clip) * advantages))
  clipped = old_values + jnp.clip(values - old_values, -clip, clip)
  value = 0.5 * jnp.mean(jnp.maximum(jnp.square(values - returns), jnp.square(clipped - returns)))
  ent = jnp.mean(entropy(logits))
  return policy + value_coef * value - entropy_coef * ent, {
    "policy_loss": policy,
    "value_loss": value,
    "entropy": ent,
    "clip_fraction": jnp.mean((jnp.abs(ratio - 1) > clip).astype(jnp.float32)),
  }
