"""Gymnasium interfaces to the jitted envs: `jaxnav/ObjectNav-v0` (and its batched vector env), `jaxnav/RoomNav-v0`."""

import functools

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from jaxnav import devices as devices_lib
from jaxnav import frames
from jaxnav import layout as layout_lib
from jaxnav.envs.objnav import ObjectNav
from jaxnav.envs.roomnav import RoomNav
from jaxnav.spec import built_in_specs, load_spec, with_horizon
from jaxnav.wrappers.autoreset import AutoReset


def observation_space(spec, num_targets: int | None = None) -> gym.spaces.Dict:
  """One ObjectNav observation (shared by the MuJoCo C twin; RoomNav's targets are the room types)."""
  r, n_cls = spec.sensor["rays"], len(spec.class_names)
  return gym.spaces.Dict(
    {
      "depth": gym.spaces.Box(0.0, spec.sensor["max_range"], (r,), np.float32),
      "classes": gym.spaces.MultiDiscrete(np.full(r, n_cls), dtype=np.int32),
      "views": gym.spaces.MultiBinary((3, n_cls)),
      "room": gym.spaces.MultiBinary(spec.num_rooms),
      "target": gym.spaces.Discrete(num_targets or spec.num_targets),
    }
  )


def to_numpy(obs: dict) -> dict:
  """Host copies with the dtypes the spaces declare (a Discrete target is a plain int for one env)."""
  target = np.asarray(obs["target"], np.int64)
  return {
    "depth": np.asarray(obs["depth"], np.float32),
    "classes": np.asarray(obs["classes"], np.int32),
    "views": np.asarray(obs["views"], np.int8),
    "room": np.asarray(obs["room"], np.int8),
    "target": int(target) if target.ndim == 0 else target,
  }


def _make_env(spec, ruleset, max_episode_steps, env_class=ObjectNav) -> ObjectNav:
  """The env of a spec (a SceneSpec, a file or a built-in name); `max_episode_steps` (gymnasium's, None: the
  spec's) becomes its horizon, so that its own truncation and gymnasium's TimeLimit agree."""
  spec = load_spec(spec) if spec is None or not hasattr(spec, "grid") else spec
  spec = with_horizon(spec, max_episode_steps) if max_episode_steps else spec
  return env_class(spec, spec.ruleset(ruleset) if isinstance(ruleset, str) else ruleset)


@functools.lru_cache(maxsize=16)
def _compiled(spec, ruleset, max_episode_steps, env_class):
  """(env, jitted reset(key) -> (obs, state, params), jitted step): one per built-in spec name, so that the envs of
  a vector of them (SB3's DummyVecEnv, gymnasium's SyncVectorEnv) share one compiled program rather than compile
  their own. They share the env object too: its settings are not to be changed on one of them."""
  env = _make_env(spec, ruleset, max_episode_steps, env_class)

  def reset(key):
    params = env.sample_params(key)
    obs, state = env.reset(key, params)
    return obs, state, params

  return env, jax.jit(reset), jax.jit(env.step)


class ObjectNavGym(gym.Env):
  """One jaxnav ObjectNav episode at a time; every reset samples a new house and target. `render_mode="rgb_array"`:
  `render()` gives a top-down frame (the house, the robot, its path and rays, the target's instances as stars)."""

  metadata = {"render_modes": ["rgb_array"], "render_fps": frames.FPS}
  env_class, task = ObjectNav, "find"  # the env, and the verb of a frame's caption

  def __init__(self, spec=None, ruleset="keys", render_mode: str | None = None, max_episode_steps: int | None = None):
    if render_mode not in (None, *self.metadata["render_modes"]):
      raise ValueError(f"render_mode: expected one of {self.metadata['render_modes']} or None, got {render_mode!r}")
    self.render_mode, self._canvas, self._poses = render_mode, None, []
    # a built-in spec by name: compiled once per process (a file may change, a SceneSpec is not hashable)
    named = (spec is None or spec in built_in_specs()) and isinstance(ruleset, str)
    make = _compiled if named else _compiled.__wrapped__
    self.env, self._reset, self._step = make(spec, ruleset, max_episode_steps, self.env_class)
    self.observation_space = observation_space(self.env.spec, len(self.env.target_names))
    self.action_space = gym.spaces.Discrete(self.env.num_actions)

  def reset(self, *, seed=None, options=None):
    super().reset(seed=seed)
    key = jax.random.key(int(self.np_random.integers(2**31)))
    obs, self._state, self._params = self._reset(key)
    self._obs, self._status, self._canvas = to_numpy(obs), "", None
    if self.render_mode:  # the poses render() draws the path from; an env that never renders copies none
      self._poses = [np.asarray(self._params.layout.spawn)]
    return self._obs, {}

  def step(self, action):
    action = int(action)
    obs, self._state, reward, done, info = self._step(jax.random.key(0), self._state, jnp.int32(action), self._params)
    truncated, success = bool(info["truncated"]), bool(info["success"])
    self._obs, self._status = to_numpy(obs), "success" if success else "failure" if done else ""
    if self.render_mode:
      self._poses.append(np.asarray(info["pose"]))
    return self._obs, float(reward), bool(done) and not truncated, truncated, {"success": success}

  def render(self):
    if self.render_mode is None or not self._poses:
      gym.logger.warn("render() needs render_mode='rgb_array' and a reset() first")
      return None
    if self._canvas is None:  # the house is drawn once per episode
      params = jax.device_get(self._params)
      caption = f"{self.task} the {self.env.target_names[int(params.target)]}"
      self._canvas = frames.EpisodeCanvas(self.env.spec, params.layout, params.geoms, self.goals(params), caption)
    return self._canvas.frame(self._poses, self._obs["depth"], len(self._poses) - 1, self._status)

  def goals(self, params) -> np.ndarray:
    """(N, 2) where the episode can end: every instance of the target class."""
    return params.layout.target_pos[params.layout.target_class == params.target]


class RoomNavGym(ObjectNavGym):
  """One jaxnav RoomNav episode at a time (BRM's task: reach a room of the target type); frames as ObjectNav's,
  the target rooms' centres as stars."""

  env_class, task = RoomNav, "go to"

  def goals(self, params) -> np.ndarray:
    return layout_lib.make_grid(self.env.spec).cell_center[params.layout.room_type == params.target]


class ObjectNavVector(VectorEnv):
  """`num_envs` episodes stepped by one jitted, vmapped program; finished ones restart in the same step (their
  last observation and info in `info["final_obs"]`, `info["final_info"]`, as gymnasium's vector envs give them).

  New tasks come from a pool of `pool_size` houses sampled at reset (sampling inside every step would cost
  an all-pairs shortest-path solve per env per step). With `devices` > 1 the envs are split over that many
  devices (on a CPU: host devices, XLA_FLAGS=--xla_force_host_platform_device_count=N), one core each.
  """

  metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

  def __init__(
    self,
    num_envs: int = 16,
    spec=None,
    ruleset="keys",
    pool_size: int = 1024,
    devices: int = 1,
    max_episode_steps: int | None = None,
  ):
    devices_lib.check(devices, num_envs)
    self.env = _make_env(spec, ruleset, max_episode_steps)
    self.num_envs, self.devices = num_envs, devices
    self.pool_size = max(pool_size, num_envs)
    self.single_observation_space = observation_space(self.env.spec)
    self.single_action_space = gym.spaces.Discrete(self.env.num_actions)
    self.observation_space = batch_space(self.single_observation_space, num_envs)
    self.action_space = batch_space(self.single_action_space, num_envs)
    auto = AutoReset(self.env)

    def step(key, vstate, action, pool):
      k_next, k_step = jax.random.split(key)
      out = jax.vmap(auto.step, in_axes=(0, 0, 0, None))(jax.random.split(k_step, num_envs), vstate, action, pool)
      return k_next, out

    self._reset = jax.jit(lambda key: auto.init(key, num_envs, self.pool_size))
    self._step = jax.jit(step, donate_argnums=(0, 1))  # the old key and states are dropped: reuse their buffers

  def reset(self, *, seed=None, options=None):
    super().reset(seed=seed)
    key = jax.random.key(int(self.np_random.integers(2**31)))
    self._key, k_reset = jax.random.split(key)
    obs, self._vstate, self._pool = self._reset(k_reset)
    if self.devices > 1:  # the batch axis split over the devices, the pool and key on all of them
      self._vstate = jax.device_put(self._vstate, devices_lib.agent_sharding(self.devices, self._vstate))
      self._actions = devices_lib.agent_sharding(self.devices, jnp.zeros(self.num_envs))
      everywhere = self._actions.update(spec=jax.sharding.PartitionSpec())
      self._pool, self._key = jax.device_put((self._pool, self._key), everywhere)
    return to_numpy(obs), {}

  def step(self, actions):
    actions = jnp.asarray(np.asarray(actions), jnp.int32)
    if self.devices > 1:
      actions = jax.device_put(actions, self._actions)
    self._key, (obs, self._vstate, reward, done, info) = self._step(self._key, self._vstate, actions, self._pool)
    # one device_get for what every step hands back: the copies run together, not one after another
    obs, reward, done, truncated, success = jax.device_get((obs, reward, done, info["truncated"], info["success"]))
    infos = {"success": success, "_success": np.ones(self.num_envs, bool)}
    if done.any():  # only then the finished episodes' last observations
      final = to_numpy(info["final_obs"])
      infos["final_obs"] = np.array(
        [
          {**{k: v[i] for k, v in final.items()}, "target": int(final["target"][i])} if d else None
          for i, d in enumerate(done)
        ],
        dtype=object,
      )
      infos["final_info"] = {"success": success, "_success": done}
      infos["_final_obs"] = infos["_final_info"] = done
    return to_numpy(obs), np.asarray(reward, np.float64), done & ~truncated, truncated, infos
