"""Batching for pure envs: an auto-resetting wrapper over a pool of tasks, and a scanned rollout helper.

The pool holds each task's first observation and state (as brax's AutoResetWrapper keeps its first state), so a
finished episode restarts in the same step without a second observation: one ray scan per env step.
"""

from typing import Callable

import jax
import jax.numpy as jnp

from jaxnav import struct


@struct.dataclass
class Pool:
  """Tasks to restart in, with their first observation and state (leading axis: pool size)."""

  params: object
  obs: dict
  state: object


@struct.dataclass
class VecState:
  """An auto-resetting env's state: the episode state and its task's index in the pool (an index, not the task:
  a task's roadmap and distance tables are ~20 kB an env that the step never reads, and carrying and selecting
  them cost ≈ 1/6 of the vector env's step)."""

  state: object
  task: jax.Array  # () int32


def task_params(pool: Pool, task: jax.Array):
  """The env params of pool task(s) `task` (an index, or (B,) indices for a batch)."""
  return jax.tree_util.tree_map(lambda x: x[task], pool.params)


def _pick(done, new, old):
  return jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), new, old)


class AutoReset:
  """`env` (reset/step/sample_params) whose finished episodes restart at once in a task drawn from a pool
  (gymnasium's same-step autoreset). `step` is one env's; vmap it over the batch with the pool shared."""

  def __init__(self, env):
    self.env = env

  def make_pool(self, key: jax.Array, size: int) -> Pool:
    k_params, k_reset = jax.random.split(key)
    return self.pool_of(jax.vmap(self.env.sample_params)(jax.random.split(k_params, size)), k_reset)

  def pool_of(self, params, key: jax.Array | None = None) -> Pool:
    """The pool of the given (P,) tasks, each reset once (with `key`'s split; default key 0)."""
    n = jax.tree_util.tree_leaves(params)[0].shape[0]
    key = jax.random.key(0) if key is None else key
    obs, state = jax.vmap(self.env.reset)(jax.random.split(key, n), params)
    return Pool(params=params, obs=obs, state=state)

  def init(self, key: jax.Array, batch: int, pool_size: int):
    """A pool of max(pool_size, batch) tasks and `batch` episodes started in its first tasks: (obs, VecState,
    pool). Pure, so jit it (batch and pool_size static)."""
    pool = self.make_pool(key, max(pool_size, batch))
    first = jax.tree_util.tree_map(lambda x: x[:batch], pool)
    return first.obs, VecState(state=first.state, task=jnp.arange(batch, dtype=jnp.int32)), pool

  def step(self, key: jax.Array, vstate: VecState, action: jax.Array, pool: Pool):
    """Steps; where done, the returned observation and state are a fresh pool task's first ones, and
    info["final_obs"] is the finished episode's last observation (the vector env reports it; jit drops it where
    nothing reads it)."""
    k_step, k_pool = jax.random.split(key)
    obs, state, reward, done, info = self.env.step(k_step, vstate.state, action, task_params(pool, vstate.task))
    index = jax.random.randint(k_pool, (), 0, jax.tree_util.tree_leaves(pool.params)[0].shape[0])
    fresh_obs, fresh_state = jax.tree_util.tree_map(lambda x: x[index], (pool.obs, pool.state))
    vstate = VecState(state=_pick(done, fresh_state, state), task=jnp.where(done, index, vstate.task))
    return _pick(done, fresh_obs, obs), vstate, reward, done, {**info, "final_obs": obs}


def rollout(auto: AutoReset, key: jax.Array, obs, vstate: VecState, pool: Pool, steps: int, act: Callable):
  """`steps` batched auto-resetting steps of actions `act(key, obs) -> (B,)`: the final (obs, VecState) and per
  step (T, B) done, success, episode length and reward."""
  batch = vstate.task.shape[0]
  step = jax.vmap(auto.step, in_axes=(0, 0, 0, None))

  def body(carry, k):
    obs, vstate = carry
    k_act, k_step = jax.random.split(k)
    obs, vstate, reward, done, info = step(jax.random.split(k_step, batch), vstate, act(k_act, obs), pool)
    return (obs, vstate), (done, info["success"], info["steps"], reward)

  return jax.lax.scan(body, (obs, vstate), jax.random.split(key, steps))


def random_actions(num_actions: int) -> Callable:
  """act(key, obs) -> (B,) uniform actions among the first `num_actions`."""
  return lambda key, obs: jax.random.randint(key, obs["target"].shape, 0, num_actions)
