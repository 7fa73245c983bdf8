"""ObjectNav: gymnasium conformance, the vector env, rewards, and compile-once reset/step."""
import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import jaxnav  # registers jaxnav/ObjectNav-v0
from jaxnav import world
from jaxnav.envs.objnav import DONE, MOVE, STEP_PENALTY, SUCCESS_REWARD, ObjectNav
from jaxnav.layout import fixed_generator
from jaxnav.wrappers.autoreset import AutoReset


def test_check_env_passes():
  env = gym.make("jaxnav/ObjectNav-v0")
  check_env(env.unwrapped, skip_render_check=True)
  obs, _ = env.reset(seed=1)
  assert env.observation_space.contains(obs)
  obs, reward, terminated, truncated, info = env.step(MOVE)
  assert reward == pytest.approx(STEP_PENALTY) and not terminated and not truncated


def test_vector_env_autoresets():
  vec = gym.make_vec("jaxnav/ObjectNav-v0", num_envs=4, vectorization_mode="vector_entry_point", pool_size=8)
  obs, _ = vec.reset(seed=0)
  assert obs["depth"].shape == (4, vec.unwrapped.env.spec.sensor["rays"])
  assert vec.observation_space.contains(obs)
  obs, reward, terminated, truncated, info = vec.step(np.array([MOVE, DONE, MOVE, DONE]))
  assert terminated.tolist() == [False, True, False, True]
  assert vec.observation_space.contains(obs)
  np.testing.assert_allclose(reward[[0, 2]], STEP_PENALTY)
  vec.close()


def test_done_with_target_visible_is_success(env):
  params = jax.jit(env.sample_params)(jax.random.key(4))
  obs, state = jax.jit(env.reset)(jax.random.key(0), params)
  step = jax.jit(env.step)
  _, _, reward, done, info = step(jax.random.key(0), state.replace(visible=jnp.array(True)), jnp.int32(DONE), params)
  assert bool(done) and bool(info["success"])
  assert float(reward) == pytest.approx(STEP_PENALTY + SUCCESS_REWARD)
  _, _, reward, done, info = step(jax.random.key(0), state.replace(visible=jnp.array(False)), jnp.int32(DONE), params)
  assert bool(done) and not bool(info["success"]) and float(reward) == pytest.approx(STEP_PENALTY)


def test_target_becomes_visible_at_its_landmark(env):
  """Standing at the approach pose of the target's landmark, facing the target, the scan sees it."""
  params = jax.jit(env.sample_params)(jax.random.key(7))
  layout = jax.tree_util.tree_map(np.asarray, params.layout)
  slot = int(np.flatnonzero(layout.target_class == int(params.target))[0])
  node = np.asarray(jaxnav.make_grid(env.spec).node_pos)[layout.approach_node(layout.target_furn[slot])]
  d = layout.target_pos[slot] - node
  pose = jnp.array([node[0], node[1], np.arctan2(d[1], d[0])], jnp.float32)
  observe = jax.jit(lambda p: env.observe(world.reset_data(env.world, pose), p))
  obs, visible = observe(params)
  assert bool(visible)
  assert obs["views"][1, 2 + env.spec.num_furniture + int(params.target)]


def test_reset_and_step_compile_once(env):
  traces = {"reset": 0, "step": 0}

  def reset(key, params):
    traces["reset"] += 1
    return env.reset(key, params)

  def step(key, state, action, params):
    traces["step"] += 1
    return env.step(key, state, action, params)

  b = 8
  sample = jax.jit(jax.vmap(env.sample_params))
  reset_b, step_b = jax.jit(jax.vmap(reset)), jax.jit(jax.vmap(step))
  for seed in range(3):  # new houses, targets and actions every time: data, not structure
    keys = jax.random.split(jax.random.key(seed), b)
    params = sample(keys)
    _, state = reset_b(keys, params)
    for a in range(3):
      _, state, reward, _, _ = step_b(keys, state, jnp.full(b, a, jnp.int32), params)
  jax.block_until_ready(reward)
  assert traces == {"reset": 1, "step": 1}


def test_autoreset_restarts_finished_episodes_from_the_pool(env):
  """A fixed generator makes every pool task the same house: a Done restarts at t = 0 at its spawn with its first
  observation; an unfinished episode goes on."""
  house = jax.jit(env.generator)(jax.random.key(5))
  auto = AutoReset(ObjectNav(env.spec, generator=fixed_generator(house)))
  obs, vstate, pool = jax.jit(auto.init, static_argnums=(1, 2))(jax.random.key(0), 2, 4)
  np.testing.assert_array_equal(pool.params.layout.spawn, np.broadcast_to(house.spawn, pool.params.layout.spawn.shape))
  step = jax.jit(jax.vmap(auto.step, in_axes=(0, 0, 0, None)))
  keys = jax.random.split(jax.random.key(1), 2)
  obs1, vstate1, _, done, _ = step(keys, vstate, jnp.array([MOVE, MOVE]), pool)
  obs2, vstate2, _, done2, info = step(keys, vstate1, jnp.array([MOVE, DONE]), pool)
  assert not done.any() and done2.tolist() == [False, True] and info["steps"].tolist() == [2, 2]
  assert vstate2.state.t.tolist() == [2, 0]
  np.testing.assert_array_equal(vstate2.state.data.qpos[1], vstate.state.data.qpos[1])  # back at the spawn
  np.testing.assert_array_equal(obs2["depth"][1], obs["depth"][1])  # the first observation again
  assert not np.array_equal(vstate2.state.data.qpos[0], vstate.state.data.qpos[0])  # episode 0 moved on
