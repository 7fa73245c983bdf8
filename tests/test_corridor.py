"""The corridor toy env and the episode statistics on it, and the on-policy trainer learning to navigate (brax's
fast.py idea): in corridors whose target is out of view at the spawn, PPO must pass a success that the random
policy and "Done when the target is in view" (which never leaves the spawn) stay far below."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny import tiny_spec

from jaxnav.algos import on_policy
from jaxnav.envs.corridor import Corridor
from jaxnav.envs.objnav import DONE, LEFT, MOVE
from jaxnav.nn import actor_critic
from jaxnav.wrappers.autoreset import AutoReset, rollout
from jaxnav.wrappers.episode import EpisodeStats

THRESHOLD = 0.8  # success of the training episodes over the last 10 updates (here both seeds reach 1.0)


@pytest.fixture(scope="module")
def corridor():
  spec = tiny_spec()  # 9 rays, 30-step episodes
  return Corridor(spec, (1.75, 4.0))


def success_rate(env, act, key, envs=64, steps=300) -> float:
  """Success per ended episode of a memoryless policy act(key, obs) -> (B,) over `steps` auto-resetting steps."""
  auto = AutoReset(env)
  obs, vstate, pool = auto.init(key, envs, envs)
  _, (done, success, _, _) = jax.jit(lambda o, v, p, k: rollout(auto, k, o, v, p, steps, act))(obs, vstate, pool, key)
  return float(success.sum() / done.sum())


def test_the_target_is_never_in_view_at_the_spawn(corridor):
  params = jax.vmap(corridor.sample_params)(jax.random.split(jax.random.key(0), 256))
  _, state = jax.vmap(corridor.reset)(jax.random.split(jax.random.key(1), 256), params)
  assert not np.asarray(state.visible).any()


def test_episode_statistics_of_a_hand_worked_episode(corridor):
  """2.5 m corridor: turn (wall ahead), turn back, 4 moves (1 m: the far end 1.5 m ahead, in view), Done."""
  spec = corridor.spec
  env = EpisodeStats(corridor, lambda p: p.length - spec.sensor["visible_distance"])
  params = corridor.sample_params(jax.random.key(0)).replace(length=jnp.float32(2.5))
  obs, state = env.reset(jax.random.key(0), params)
  assert float(state.optimal) == pytest.approx(1.0)
  for action in (LEFT, LEFT, MOVE, MOVE, MOVE, MOVE):
    obs, state, reward, done, info = env.step(jax.random.key(0), state, action, params)
    assert not done
  assert bool(state.env.visible)
  _, _, reward, done, info = env.step(jax.random.key(0), state, DONE, params)
  ep = info["episode"]
  assert done and bool(ep["success"]) and int(ep["length"]) == 7
  assert float(ep["return"]) == pytest.approx(7 * -0.01 + 5.0, abs=1e-5)
  assert float(ep["spl"]) == pytest.approx(1.0)  # 1 m driven on a 1 m optimal path; turns cost no metres
  # a false Done at the spawn: no success, SPL 0, the return the step penalty alone
  _, state = env.reset(jax.random.key(0), params)
  *_, info = env.step(jax.random.key(0), state, DONE, params)
  assert not bool(info["episode"]["success"]) and float(info["episode"]["spl"]) == 0.0
  assert float(info["episode"]["return"]) == pytest.approx(-0.01)


def test_ppo_navigates_where_the_shortcuts_fail(corridor):
  spec = corridor.spec
  in_view = lambda key, obs: jnp.where((obs["classes"] >= 2 + spec.num_furniture).any(-1), DONE, LEFT)
  uniform = lambda key, obs: jax.random.randint(key, obs["target"].shape, 0, corridor.num_actions)
  shortcuts = {
    "done_when_in_view": success_rate(corridor, in_view, jax.random.key(2)),
    "random": success_rate(corridor, uniform, jax.random.key(3)),
  }
  assert all(s < THRESHOLD / 10 for s in shortcuts.values()), shortcuts  # here 0.0 and 0.012

  stats = EpisodeStats(corridor, lambda p: p.length - spec.sensor["visible_distance"])
  net = actor_critic.from_config(actor_critic.Network(hidden=32), spec, corridor.num_actions)
  learning = on_policy.Learning(lr=3e-3, epochs=2, minibatches=2)
  trainer = on_policy.make_trainer(stats, net, learning, "ppo", envs=32, rollout=16, seeds=2)
  tasks = trainer.tasks(jax.vmap(corridor.sample_params)(jax.random.split(jax.random.key(4), 16)))
  state = jax.jit(trainer.init)(jax.random.key(0), tasks)
  _, curves = jax.jit(lambda s, t: trainer.run(s, 150, t))(state, tasks)
  success = np.asarray(curves["success"])  # (seeds, updates)
  assert (success[:, -10:].mean(1) >= THRESHOLD).all(), success[:, -10:].mean(1)
  # it drives: episodes last longer than a Done at the spawn, and the return includes the success reward
  assert (np.asarray(curves["length"])[:, -10:].mean(1) > 3).all()
  assert (np.asarray(curves["return"])[:, -10:].mean(1) > 3).all()
