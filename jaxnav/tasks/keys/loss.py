"""The keys task's REINFORCE loss — one episode of picks, its surrogate with a per-pick baseline and the entropy
bonus — shared by the study, text-MAML's inner and outer losses, its plain agent and the bench."""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.algos import reinforce
from jaxnav.tasks.keys import env


class Played(NamedTuple):
  """One episode of picks drawn from a policy's logits."""

  log_probs: jax.Array  # (K,) log π of each pick given the earlier ones
  reward: jax.Array  # (K,) 1 at the pick that finds the target
  taken: jax.Array  # (K,) bool picks made (up to and including the success)
  success: jax.Array  # () bool
  steps: jax.Array  # () int32 picks made


def play(key: jax.Array, logits: jax.Array, task: env.KeysTask) -> Played:
  _, log_probs, taken, success, steps = env.rollout(key, logits, task)
  reward = jnp.where(success & (jnp.arange(env.MAX_PICKS) == steps - 1), 1.0, 0.0)
  return Played(log_probs, reward, taken, success, steps)


def surrogate(
  logits: jax.Array, task: env.KeysTask, played: Played, baseline: jax.Array, *, gamma: float, entropy: float
) -> jax.Array:
  """() REINFORCE surrogate of one played episode with baseline (K,), minus the entropy bonus of the first pick."""
  loss, _ = reinforce.loss(played.log_probs, played.reward, played.taken, gamma=gamma, baseline=baseline)
  return loss - entropy * reinforce.entropy(logits, task.pose_mask)


def batch_baseline(played: Played) -> jax.Array:
  """(K,) the mean reward of each pick over a batch of (E,) episodes that made it (γ = 0: reward = return)."""
  return played.reward.sum(0) / jnp.maximum(played.taken.sum(0), 1)


def moving_baseline(baseline: jax.Array, returns: jax.Array, taken: jax.Array, decay: float) -> jax.Array:
  """(K,) E[return from pick t | pick t taken], a moving average over updates of a batch's (E, K) returns."""
  if not decay:
    return baseline
  seen = jnp.sum(returns, 0) / jnp.maximum(jnp.sum(taken, 0), 1)
  decay = jnp.where(jnp.any(taken, 0), decay, 1.0)  # picks no episode reached keep theirs
  return decay * baseline + (1 - decay) * seen
