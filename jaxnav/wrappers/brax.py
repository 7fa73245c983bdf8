"""brax `Env` adapter, so brax's training code (wrappers, PPO, SAC) can drive ObjectNav. Imports brax: keep lazy."""

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State

from jaxnav import struct
from jaxnav.envs.objnav import ObjectNav


def flat_observation(env: ObjectNav, obs: dict) -> jax.Array:
  """(R + 3*classes + K + T,) floats: normalised depth, view class sets, room bits, target one-hot."""
  s = env.spec
  return jnp.concatenate(
    [
      obs["depth"] / s.sensor["max_range"],
      obs["views"].reshape(-1).astype(jnp.float32),
      obs["room"].astype(jnp.float32),
      jax.nn.one_hot(obs["target"], s.num_targets),
    ]
  )


def device_put_replicated(x, devices):
  """Each leaf stacked len(devices) times on a new leading axis, slice i on devices[i]: the removed jax API."""
  sharding = jax.sharding.NamedSharding(
    jax.sharding.Mesh(np.array(devices), ("devices",)), jax.sharding.PartitionSpec("devices")
  )
  return jax.tree.map(lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * len(devices)), sharding), x)


def ensure_brax_compat() -> None:
  """Puts back into `jax` the functions brax's trainers call that this jax lacks; a no-op where jax has them."""
  if not hasattr(jax, "device_put_replicated"):  # brax 0.14.2's PPO/SAC/APG call it; jax 0.10 removed it
    jax.device_put_replicated = device_put_replicated


ensure_brax_compat()


@struct.dataclass
class Episode:
  """brax's pipeline_state here: the env state and the task (house and target) it plays."""

  state: object
  params: object


class BraxObjectNav(Env):
  """Each reset samples a new house and target. Actions are scores, one per discrete action; the largest acts."""

  def __init__(self, env: ObjectNav | None = None):
    self.env = env if env is not None else ObjectNav()

  def reset(self, rng: jax.Array) -> State:
    params = self.env.sample_params(rng)
    obs, state = self.env.reset(rng, params)
    zero = jnp.zeros(())
    return State(
      pipeline_state=Episode(state=state, params=params),
      obs=flat_observation(self.env, obs),
      reward=zero,
      done=zero,
      metrics={"success": zero},
    )

  def step(self, state: State, action: jax.Array) -> State:
    """Keeps the metrics wrappers added at reset (brax's EvalWrapper adds "reward"): scan carries need the same keys."""
    episode = state.pipeline_state
    discrete = jnp.argmax(action).astype(jnp.int32)
    obs, env_state, reward, done, info = self.env.step(jax.random.key(0), episode.state, discrete, episode.params)
    return state.replace(
      pipeline_state=episode.replace(state=env_state),
      obs=flat_observation(self.env, obs),
      reward=reward,
      done=done.astype(jnp.float32),
      metrics={**state.metrics, "success": info["success"].astype(jnp.float32)},
    )

  @property
  def observation_size(self) -> int:
    s = self.env.spec
    return s.sensor["rays"] + 3 * self.env.num_classes + s.num_rooms + s.num_targets

  @property
  def action_size(self) -> int:
    return self.env.num_actions

  @property
  def backend(self) -> str:
    return "mjx"
