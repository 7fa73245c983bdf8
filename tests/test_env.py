"""ObjectNav: gymnasium conformance, the vector env, rewards, and compile-once reset/step."""

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import jaxnav  # registers jaxnav/ObjectNav-v0
from jaxnav import geodesic, splits, world
from jaxnav.envs.objnav import DONE, LEFT, MOVE, RIGHT, STEP_PENALTY, SUCCESS_REWARD, ObjectNav
from jaxnav.layout import fixed_generator, make_grid, spawn_distance
from jaxnav.wrappers.autoreset import AutoReset, task_params
from jaxnav.wrappers.gym import ObjectNavVector


@pytest.mark.parametrize("env_id", ["jaxnav/ObjectNav-v0", "jaxnav/RoomNav-v0"])
def test_check_env_passes_and_frames_show_the_robot_moving(env_id):
  env = gym.make(env_id, render_mode="rgb_array")
  assert env.spec.max_episode_steps == env.unwrapped.env.spec.actions["max_steps"]
  check_env(env.unwrapped)
  obs, _ = env.reset(seed=1)
  assert env.observation_space.contains(obs)
  first = env.render()
  for _ in range(4):  # moves ahead, turning left where a wall stops it
    before = env.unwrapped.env.pose(env.unwrapped._state)
    obs, reward, terminated, truncated, info = env.step(MOVE)
    if np.allclose(env.unwrapped.env.pose(env.unwrapped._state), before):
      obs, reward, terminated, truncated, info = env.step(LEFT)
    assert not terminated and not truncated
    if env_id == "jaxnav/ObjectNav-v0":
      assert reward == pytest.approx(STEP_PENALTY)
  second = env.render()
  assert first.dtype == np.uint8 and first.ndim == 3 and first.shape == second.shape

  def robot(frame):  # the centroid of the robot's and its path's colour
    return np.argwhere((frame == (213, 0, 249)).all(-1)).mean(0)

  assert np.linalg.norm(robot(first) - robot(second)) > 2  # pixels: the drawn robot went somewhere


def test_envs_of_one_built_in_spec_share_their_program_and_keep_their_own_episodes():
  """A vector of gym envs (SB3's DummyVecEnv) compiles once: envs of a built-in spec share reset/step, each its own
  state; an env of a spec object of its own compiles its own."""
  a, b = (gym.make("jaxnav/ObjectNav-v0").unwrapped for _ in range(2))
  assert a._step is b._step and a._reset is b._reset and a.env is b.env
  a.reset(seed=1)
  b.reset(seed=2)
  assert not np.array_equal(a._obs["depth"], b._obs["depth"]) or a._obs["target"] != b._obs["target"]
  own = jaxnav.wrappers.gym.ObjectNavGym(spec=a.env.spec)
  assert own._step is not a._step


@pytest.fixture(scope="module")
def vec():
  """Four auto-resetting envs through gymnasium's registry, compiled once for the vector-env tests (each resets)."""
  vec = gym.make_vec("jaxnav/ObjectNav-v0", num_envs=4, vectorization_mode="vector_entry_point", pool_size=8)
  yield vec
  vec.close()


def test_vector_env_autoresets(vec):
  obs, _ = vec.reset(seed=0)
  assert obs["depth"].shape == (4, vec.unwrapped.env.spec.sensor["rays"])
  assert vec.observation_space.contains(obs)
  obs, reward, terminated, truncated, info = vec.step(np.array([MOVE, DONE, MOVE, DONE]))
  assert terminated.tolist() == [False, True, False, True]
  assert vec.observation_space.contains(obs)
  np.testing.assert_allclose(reward[[0, 2]], STEP_PENALTY)


def test_done_with_target_visible_is_success(env):
  params = jax.jit(env.sample_params)(jax.random.key(4))
  obs, state = jax.jit(env.reset)(jax.random.key(0), params)
  step = jax.jit(env.step)
  _, _, reward, done, info = step(jax.random.key(0), state.replace(visible=jnp.array(True)), jnp.int32(DONE), params)
  assert bool(done) and bool(info["success"])
  assert float(reward) == pytest.approx(STEP_PENALTY + SUCCESS_REWARD)
  _, _, reward, done, info = step(jax.random.key(0), state.replace(visible=jnp.array(False)), jnp.int32(DONE), params)
  assert bool(done) and not bool(info["success"]) and float(reward) == pytest.approx(STEP_PENALTY)


def test_a_false_done_costs_what_the_option_says(env):
  """--false-done: a Done without the target in view adds its (negative) reward; a successful Done is unchanged."""
  strict = ObjectNav(env.spec, false_done=-1.0)
  params = jax.jit(strict.sample_params)(jax.random.key(4))
  _, state = jax.jit(strict.reset)(jax.random.key(0), params)
  step = jax.jit(strict.step)
  for visible, want in ((False, STEP_PENALTY - 1.0), (True, STEP_PENALTY + SUCCESS_REWARD)):
    _, _, reward, _, _ = step(jax.random.key(0), state.replace(visible=jnp.array(visible)), jnp.int32(DONE), params)
    assert float(reward) == pytest.approx(want)
  _, _, reward, _, _ = step(jax.random.key(0), state, jnp.int32(MOVE), params)
  assert float(reward) == pytest.approx(STEP_PENALTY)


def test_the_progress_reward_pays_the_metres_gained_towards_success(env):
  """--progress (Habitat's term): each step's reward is SAVN's plus `progress` × the metres the step took off the
  distance to the nearest success viewpoint, so over an episode the extra rewards sum to progress × (distance at
  the spawn − distance at the end)."""
  dense = ObjectNav(env.spec, progress=2.0)
  params = jax.jit(dense.sample_params)(jax.random.key(4))
  _, state = jax.jit(dense.reset)(jax.random.key(0), params)
  step, sparse_step = jax.jit(dense.step), jax.jit(env.step)
  distance = jax.jit(lambda s: geodesic.success_distance(env.spec, params, s.data.qpos[:2]))
  start, extra = float(distance(state)), 0.0
  for action in (MOVE, MOVE, LEFT, MOVE, MOVE, MOVE):
    _, after, reward, _, _ = step(jax.random.key(0), state, jnp.int32(action), params)
    _, _, sparse, _, _ = sparse_step(jax.random.key(0), state, jnp.int32(action), params)
    gained = float(distance(state)) - float(distance(after))
    assert float(reward) - float(sparse) == pytest.approx(2.0 * gained, abs=1e-5)
    extra, state = extra + float(reward) - float(sparse), after
  assert extra == pytest.approx(2.0 * (start - float(distance(state))), abs=1e-4) and extra != 0.0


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


def test_auto_success_ends_the_episode_on_sight_whatever_the_action(env):
  """auto_success (text-MAML, MGRL): the step that brings the target into view succeeds and ends the episode; a Done
  elsewhere is a step like any other (no false-Done cost)."""
  auto = ObjectNav(env.spec, false_done=-1.0, auto_success=True)
  params = jax.jit(auto.sample_params)(jax.random.key(7))
  layout = jax.tree_util.tree_map(np.asarray, params.layout)
  slot = int(np.flatnonzero(layout.target_class == int(params.target))[0])
  node = np.asarray(jaxnav.make_grid(auto.spec).node_pos)[layout.approach_node(layout.target_furn[slot])]
  d = layout.target_pos[slot] - node
  facing = np.arctan2(d[1], d[0])
  step = jax.jit(auto.step)

  def state_at(yaw):
    data = world.reset_data(auto.world, jnp.array([node[0], node[1], yaw], jnp.float32))
    return auto.reset(jax.random.key(0), params)[1].replace(data=data, visible=jnp.array(False))

  away = state_at(facing - np.deg2rad(auto.spec.actions["turn_deg"]))
  _, after, reward, done, info = step(jax.random.key(0), away, jnp.int32(LEFT), params)
  assert bool(after.visible) and bool(done) and bool(info["success"]) and not bool(info["truncated"])
  assert float(reward) == pytest.approx(STEP_PENALTY + SUCCESS_REWARD)
  behind = state_at(facing + np.pi)
  _, after, reward, done, info = step(jax.random.key(0), behind, jnp.int32(DONE), params)
  assert not bool(after.visible) and not bool(done) and not bool(info["success"])
  assert float(reward) == pytest.approx(STEP_PENALTY)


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


def test_autoreset_draws_a_new_task(env):
  """With the real generator: a finished episode restarts at t = 0 in a pool task (its house, target, spawn pose
  and first observation), and the restarted episodes do not all keep their old house."""
  auto = AutoReset(env)
  obs, vstate, pool = jax.jit(auto.init, static_argnums=(1, 2))(jax.random.key(0), 4, 8)
  step = jax.jit(jax.vmap(auto.step, in_axes=(0, 0, 0, None)))
  obs, vstate, _, _, _ = step(jax.random.split(jax.random.key(1), 4), vstate, jnp.full(4, MOVE), pool)
  new_obs, new, _, done, info = step(jax.random.split(jax.random.key(2), 4), vstate, jnp.full(4, DONE), pool)
  assert done.all() and (new.state.t == 0).all() and (info["steps"] == 2).all()
  last, *_ = jax.jit(jax.vmap(env.step))(
    jax.random.split(jax.random.key(2), 4), vstate.state, jnp.full(4, DONE), task_params(pool, vstate.task)
  )
  np.testing.assert_array_equal(info["final_obs"]["depth"], last["depth"])  # the finished episode's own last view
  spawns = np.asarray(pool.params.layout.spawn)
  for i in range(4):
    j = int(new.task[i])
    np.testing.assert_array_equal(new.state.data.qpos[i], spawns[j])
    np.testing.assert_array_equal(new_obs["depth"][i], pool.obs["depth"][j])
  changed = int((new.task != vstate.task).sum())
  assert changed >= 1


def _lone_target(env, params, xy, wall_at=None):
  """params whose only obstacles are the task's target at `xy` and, optionally, a wall piece centred at `wall_at`."""
  g = params.geoms
  parked = jnp.array([0.0, 0.0, world.PARKED_Z])
  pos = jnp.broadcast_to(parked, g.pos.shape)
  size = jnp.full(g.size.shape, world.PARKED_HALF)
  cls = jnp.zeros_like(g.cls)
  h = env.spec.target_half_size
  pos, size = pos.at[-1].set(jnp.array([xy[0], xy[1], h])), size.at[-1].set(jnp.full(3, h))
  cls = cls.at[-1].set(2 + env.spec.num_furniture + params.target)
  if wall_at is not None:
    pos, size = pos.at[0].set(jnp.array([wall_at[0], wall_at[1], 0.5])), size.at[0].set(jnp.array([0.05, 1.0, 0.5]))
    cls = cls.at[0].set(world.WALL_CLASS)
  return params.replace(geoms=world.Geoms(pos=pos, size=size, cls=cls))


@pytest.mark.parametrize(
  "case, target_x, wall_x, in_scan, visible",
  [
    ("in front, 1 m", 3.0, None, True, True),
    ("beyond the visible distance", 4.0, None, True, False),
    ("behind a wall", 3.0, 2.5, False, False),
    ("behind the robot", 1.0, None, False, False),
    ("under the robot", 2.0, None, True, True),
  ],
)  # targets are not solid: the rays see it from inside
def test_visibility_needs_a_clear_line_within_the_distance(env, case, target_x, wall_x, in_scan, visible):
  """The robot at (2, 2) facing +x; the target alone in the house (and a wall, if any). (Not raced against
  mj_multiRay here: it culls the non-colliding target outside the colliding boxes' bounds, which in a generated
  house enclose it; tests/test_world.py compares scans there, from inside target boxes too.)"""
  params = jax.jit(env.sample_params)(jax.random.key(4))
  params = _lone_target(env, params, (target_x, 2.0), None if wall_x is None else (wall_x, 2.0))
  pose = jnp.array([2.0, 2.0, 0.0])
  obs, seen = jax.jit(env.observe)(world.reset_data(env.world, pose), params)
  target_cls = 2 + env.spec.num_furniture + int(params.target)
  assert bool((obs["classes"] == target_cls).any()) == in_scan, case
  assert bool(seen) == visible, case


def test_vector_env_gives_final_obs_and_final_info(vec):
  """Same-step autoreset as gymnasium's own vector envs report it: the finished episodes' last observation and
  info under final_obs / final_info, masked by _final_obs / _final_info."""
  vec.reset(seed=0)
  before, *_ = vec.step(np.array([MOVE, MOVE, MOVE, MOVE]))
  after, reward, terminated, _, info = vec.step(np.array([MOVE, DONE, MOVE, MOVE]))
  assert terminated.tolist() == [False, True, False, False]
  assert info["_final_obs"].tolist() == info["_final_info"].tolist() == [False, True, False, False]
  assert info["final_obs"][0] is None and info["final_obs"][2] is None and info["final_obs"][3] is None
  last = info["final_obs"][1]
  assert vec.unwrapped.single_observation_space.contains(last)
  np.testing.assert_allclose(last["depth"], before["depth"][1], atol=0.1)  # Done only lets the last move settle
  assert not np.array_equal(last["depth"], after["depth"][1])  # not the new episode's first view
  assert info["final_info"]["success"][1] == (reward[1] > 1)  # +5 exactly when Done succeeded
  none, *_ = vec.step(np.array([MOVE, MOVE, MOVE, MOVE]))[4:]
  assert "final_obs" not in none


def test_houses_without_a_target_are_redrawn(env):
  """A generator that gives a house with no target half of the time: every task still has a target it contains."""
  good = jax.jit(env.generator)(jax.random.key(5))
  empty = good.replace(target_class=jnp.full_like(good.target_class, -1))

  def coin(key):
    heads = jax.random.bernoulli(key, 0.5)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(heads, a, b), empty, good)

  keys = jax.random.split(jax.random.key(0), 64)
  assert 10 < int(jax.vmap(lambda k: ~coin(jax.random.split(k)[0]).target_mask.any())(keys).sum()) < 54
  params = jax.jit(jax.vmap(ObjectNav(env.spec, generator=coin).sample_params))(keys)
  assert params.layout.target_mask.any(-1).all()
  assert (params.target[:, None] == params.layout.target_class).any(-1).all()


def test_vector_env_on_two_devices_steps_as_on_one(vec):
  """devices=2 splits the batch over the two host devices (conftest) and computes the same episodes as one device
  (the registry's env, `vec`)."""
  runs = []
  for v in (vec, ObjectNavVector(num_envs=4, pool_size=8, devices=2)):
    obs, _ = v.reset(seed=3)
    for a in ([MOVE, LEFT, MOVE, DONE], [MOVE, MOVE, RIGHT, MOVE]):
      obs, reward, *_ = v.step(np.array(a))
    runs.append((obs, reward))
  (obs1, r1), (obs2, r2) = runs
  np.testing.assert_allclose(obs1["depth"], obs2["depth"], atol=1e-5)
  np.testing.assert_array_equal(obs1["classes"], obs2["classes"])
  np.testing.assert_allclose(r1, r2)


def test_navigable_tasks_need_a_search(env):
  """The evaluation tasks are the first layout seeds whose task has its nearest success viewpoint at least the
  minimum away and its target out of view at the spawn, in seed order."""
  allowed = np.ones(env.spec.num_targets, bool)
  tasks, found = jax.jit(lambda: splits.navigable_tasks(env, 10**6, 24, allowed, 8, 4))()
  moves, visible = jax.vmap(lambda p: splits.task_distance(env, p))(tasks)
  found, moves, visible = np.asarray(found), np.asarray(moves), np.asarray(visible)
  assert found.all() and (moves >= 8).all() and not visible.any()
  plain = jax.jit(lambda: splits.seeded_tasks(env, 10**6, 96, allowed))()
  m, v = (np.asarray(x) for x in jax.vmap(lambda p: splits.task_distance(env, p))(plain))
  first = np.flatnonzero((m >= 8) & ~v)[:24]
  assert len(first) == 24 and first[-1] > 23  # some seeds were passed over
  np.testing.assert_array_equal(np.asarray(plain.layout.spawn)[first], np.asarray(tasks.layout.spawn))


def test_success_distance_runs_to_the_nearest_viewpoint(env):
  """0 beside the target; from the centre of its room, the straight line to the visible distance; from the spawn
  no farther than the roadmap's way to the approach pose (from which the target is seen), and nearer for some."""
  tasks = jax.jit(lambda: splits.seeded_tasks(env, 10**6, 16, np.ones(env.spec.num_targets, bool)))()
  host = jax.tree_util.tree_map(np.asarray, tasks)
  single = [i for i in range(16) if (host.layout.target_class[i] == host.target[i]).sum() == 1]
  assert single, "no task with a single instance of its target to work by hand"
  one = jax.tree_util.tree_map(lambda x: x[single[0]], tasks)
  layout = jax.tree_util.tree_map(lambda x: x[single[0]], host.layout)
  t = layout.target_pos[int(np.flatnonzero(layout.target_class == int(one.target))[0])]
  distance = jax.jit(lambda xy: geodesic.success_distance(env.spec, one, xy))
  assert float(distance(jnp.asarray(t))) == 0.0
  reach = env.spec.sensor["visible_distance"] + env.spec.target_half_size
  centre = make_grid(env.spec).cell_center[int(geodesic.cell_of(env.spec, jnp.asarray(t)))]
  assert float(distance(jnp.asarray(centre))) == pytest.approx(max(0.0, np.linalg.norm(centre - t) - reach), 1e-5)

  def approach(p):  # the roadmap's metres from the spawn to the approach pose of the nearest instance
    slots = p.layout.approach_node(p.layout.target_furn)
    dist = spawn_distance(p.layout, make_grid(env.spec))[slots]
    return jnp.min(jnp.where(p.layout.target_class == p.target, dist, jnp.inf))

  start = np.asarray(jax.vmap(lambda p: geodesic.success_distance(env.spec, p, p.layout.spawn[:2]))(tasks))
  roadmap = np.asarray(jax.vmap(approach)(tasks))
  assert (start <= roadmap + 1e-5).all() and (start < roadmap - 0.5).any()
