"""brax's own PPO trainer on the brax adapter: a few updates on a tiny setting (compilation dominates its time)."""

import dataclasses
import functools

import jax
import numpy as np
import pytest

from jaxnav.envs.objnav import ObjectNav
from jaxnav.spec import default_spec


def small_env() -> ObjectNav:
  """The default houses seen through 9 rays instead of 33: a cheaper scan, the same task."""
  spec = default_spec()
  return ObjectNav(dataclasses.replace(spec, sensor={**spec.sensor, "rays": 9}))


@pytest.mark.slow
def test_brax_ppo_trains_on_objnav():
  from brax.training.agents.ppo import networks as ppo_networks
  from brax.training.agents.ppo import train as ppo

  from jaxnav.wrappers.brax import BraxObjectNav

  calls = []
  # One training step (4 envs x 2 minibatches x 5 unroll = 40 env steps, 2 epochs: 4 PPO updates) on both host
  # devices (conftest), with an eval before and after it: brax's device_put_replicated, pmap and EvalWrapper paths
  # all run.
  _, params, metrics = ppo.train(
    BraxObjectNav(small_env()),
    num_timesteps=40,
    num_envs=4,
    episode_length=10,
    unroll_length=5,
    batch_size=4,
    num_minibatches=2,
    num_updates_per_batch=2,
    num_evals=2,
    num_eval_envs=2,
    network_factory=functools.partial(
      ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(8,), value_hidden_layer_sizes=(8,)
    ),
    progress_fn=lambda step, m: calls.append((step, m)),
  )
  assert all(np.isfinite(leaf).all() for leaf in jax.tree_util.tree_leaves(params))
  assert np.isfinite(metrics["eval/episode_reward"])
  assert "eval/episode_success" in metrics  # the adapter's own metric survives the wrappers
  assert [step for step, _ in calls] == [0, 40]


def test_the_benchs_brax_networks_are_braxs():
  """bench.objnav.brax_mlp_net (jaxnav's trainer racing brax's PPO network for network) computes what brax's
  categorical_networks compute from the same weights: the policy logits and the value of the same observations."""
  from jaxnav.bench.objnav import brax_mlp_net, categorical_networks
  from jaxnav.wrappers.brax import BraxObjectNav, flat_observation

  env = small_env()
  ours = brax_mlp_net(env)
  params = ours.init(jax.random.key(0))
  obs = jax.vmap(env.reset)(
    jax.random.split(jax.random.key(1), 3), jax.vmap(env.sample_params)(jax.random.split(jax.random.key(2), 3))
  )[0]
  flat = jax.vmap(lambda o: flat_observation(env, o))(obs)
  theirs = categorical_networks(BraxObjectNav(env).observation_size, env.num_actions)

  def brax_params(mlp):  # jaxnav's [{w, b}, ...] as brax's flax MLP {"params": {"hidden_i": {kernel, bias}}}
    return {"params": {f"hidden_{i}": {"kernel": p["w"], "bias": p["b"]} for i, p in enumerate(mlp)}}

  _, logits, value = ours.apply(params, (), obs, None)
  np.testing.assert_allclose(
    theirs.policy_network.apply(None, brax_params(params["policy"]), flat), logits, rtol=1e-5, atol=1e-6
  )
  np.testing.assert_allclose(
    theirs.value_network.apply(None, brax_params(params["value"]), flat), value, rtol=1e-5, atol=1e-6
  )
  assert np.ptp(np.asarray(logits), 0).max() > 1e-4  # the observations do differ
