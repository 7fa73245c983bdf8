"""The objnav bench's PyTorch peer computes what jaxnav's PPO trainer computes: from the same parameters and the
same MuJoCo C observations, the same logits and values as the "ff" actor-critic; the same GAE and PPO loss."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.algos import a2c_ppo as ac
from jaxnav.algos.on_policy import Learning
from jaxnav.mujoco_c import batch_observation, export_scene, lean_envs
from jaxnav.nn.actor_critic import make_actor_critic

torch = pytest.importorskip("torch")  # a bench-only extra
from jaxnav.bench import torch_ppo  # noqa: E402 - imports torch

TOL = dict(rtol=1e-5, atol=1e-5)  # float32 on both sides, summed in different orders
L = Learning()
ENVS, STEPS = 4, 6


@pytest.fixture(scope="module")
def observed(spec, env):
  """(jax obs, torch obs, prev actions) of ENVS MuJoCo C envs on 4 sampled tasks after STEPS random steps each:
  the observations the torch peer feeds its network, varied past the spawn pose, and previous actions 1 .. 4
  ('none', an episode's start, among them)."""
  params = jax.tree_util.tree_map(
    np.asarray, jax.jit(jax.vmap(env.sample_params))(jax.random.split(jax.random.key(0), ENVS))
  )
  obs = batch_observation(spec, ENVS)
  envs = lean_envs(spec, [export_scene(spec, params, i) for i in range(ENVS)], obs)
  rng = np.random.default_rng(0)
  for e in envs:
    e.restart()
    for a in rng.integers(0, 3, STEPS):  # moves and turns: no episode ends
      e.transition(int(a))
      e.observe()
  obs = {**{k: v.copy() for k, v in obs.items()}, "target": params.target.astype(np.int64)}
  prev = (np.arange(ENVS) + 1) % (env.num_actions + 1)
  return obs, {k: torch.from_numpy(v) for k, v in obs.items()}, prev


def test_network_matches_the_ff_actor_critic(spec, env, observed):
  """jaxnav's parameters loaded into the port give its logits and values; a fresh port initialises alike
  (shapes, zero biases, the damped policy head)."""
  obs, t_obs, prev = observed
  net = make_actor_critic(spec, env.num_actions, 64, "ff", 16)
  params = net.init(jax.random.key(1))
  params = {**params, "policy": {**params["policy"], "w": params["policy"]["w"] * 100}}  # logits that differ
  _, logits, value = net.apply(params, (), {k: jnp.asarray(v) for k, v in obs.items()}, jnp.asarray(prev))
  model = torch_ppo.ActorCritic(spec, env.num_actions, 64, 16)
  model.load_state_dict(torch_ppo.state_dict_of(params))
  t_logits, t_value = model(t_obs, torch.from_numpy(prev))
  np.testing.assert_allclose(t_logits.detach().numpy(), np.asarray(logits), **TOL)
  np.testing.assert_allclose(t_value.detach().numpy(), np.asarray(value), **TOL)
  assert np.ptp(np.asarray(logits), 0).max() > 1e-3  # the envs' inputs do differ

  torch.manual_seed(0)
  fresh = torch_ppo.ActorCritic(spec, env.num_actions, 64, 16).state_dict()
  expected = torch_ppo.state_dict_of(net.init(jax.random.key(2)))
  assert {k: v.shape for k, v in fresh.items()} == {k: v.shape for k, v in expected.items()}
  assert all(not fresh[k].any() for k in fresh if k.endswith("bias"))
  fan_out, fan_in = fresh["policy.weight"].shape
  xavier = np.sqrt(6 / (fan_in + fan_out))  # the bound of an undamped head
  assert 0 < fresh["policy.weight"].abs().max() <= 0.01 * xavier  # damped to 1 %


def test_gae_and_ppo_loss_match_jaxnav():
  """A (T, B) rollout batch with episode ends, some of them time-limit cut-offs: the port's GAE and clipped PPO loss
  (gradients through logits and values) are jaxnav's."""
  T, B, A = 5, 3, 4
  k = jax.random.split(jax.random.key(3), 6)
  rewards = jax.random.normal(k[0], (T, B))
  values = jax.random.normal(k[1], (T, B))
  dones = jax.random.bernoulli(k[2], 0.3, (T, B))
  last = jax.random.normal(k[3], (B,))
  truncated = dones & jax.random.bernoulli(k[4], 0.5, (T, B))
  finals = jax.random.normal(k[5], (T, B))
  adv, ret = ac.gae(rewards, values, dones, last, L.gamma, 0.95, truncated, finals)  # λ < 1: the weighting too
  t = lambda x: torch.from_numpy(np.array(x))  # noqa: E731
  t_adv, t_ret = torch_ppo.gae(t(rewards), t(values), t(dones), t(last), L.gamma, 0.95, t(truncated), t(finals))
  np.testing.assert_allclose(t_adv.numpy(), np.asarray(adv), **TOL)
  np.testing.assert_allclose(t_ret.numpy(), np.asarray(ret), **TOL)

  logits = jax.random.normal(k[4], (T, B, A))
  actions = jax.random.randint(k[5], (T, B), 0, A)
  old_log_probs = ac.log_prob(logits + 0.3 * jax.random.normal(k[0], (T, B, A)), actions)  # ratios beyond 1 ± ε
  old_values = values + 0.5 * jax.random.normal(k[1], (T, B))
  new_values = values + 0.1

  def loss(logits, values):
    return ac.ppo_loss(logits, values, actions, old_log_probs, old_values, adv, ret, L.clip, L.value_coef, L.entropy)[0]

  value, (g_logits, g_values) = jax.value_and_grad(loss, (0, 1))(logits, new_values)
  t_logits, t_values = t(logits).requires_grad_(), t(new_values).requires_grad_()
  t_loss = torch_ppo.ppo_loss(
    t_logits,
    t_values,
    t(actions).long(),
    t(old_log_probs),
    t(old_values),
    t(adv),
    t(ret),
    L.clip,
    L.value_coef,
    L.entropy,
  )
  t_loss.backward()
  np.testing.assert_allclose(t_loss.item(), float(value), **TOL)
  np.testing.assert_allclose(t_logits.grad.numpy(), np.asarray(g_logits), **TOL)
  np.testing.assert_allclose(t_values.grad.numpy(), np.asarray(g_values), **TOL)


def test_lstm_peer_gives_jaxnavs_ppo_loss_and_gradients(spec, env, observed):
  """The LSTM port replaying a minibatch's (T, b) sequences from a mid-episode core state, the core zeroed where
  episodes start, gives jaxnav's unroll: the same logits, PPO loss and gradient for every parameter."""
  obs, _, prev = observed
  T, b = 3, ENVS
  net = make_actor_critic(spec, env.num_actions, 64, "lstm", 16)
  params = net.init(jax.random.key(1))
  params = {**params, "policy": {**params["policy"], "w": params["policy"]["w"] * 100}}  # logits that differ
  steps = {k: np.stack([np.roll(v, t, 0) for t in range(T)]) for k, v in obs.items()}  # (T, b, ...) varied
  prevs = np.stack([np.roll(prev, t) for t in range(T)])
  start = np.zeros((T, b), bool)
  start[1, 0] = start[2, 2] = True
  core = (jnp.full((b, 64), 0.3), jnp.full((b, 64), -0.2))
  k = jax.random.split(jax.random.key(4), 4)
  actions = jax.random.randint(k[0], (T, b), 0, env.num_actions)
  old_log_probs = jax.random.normal(k[1], (T, b)) - 1.5
  old_values = jax.random.normal(k[2], (T, b))
  adv, ret = jax.random.normal(k[3], (T, b)), old_values + 0.5

  def loss(p):
    logits, values = net.unroll(p, core, jax.tree_util.tree_map(jnp.asarray, steps), jnp.asarray(prevs), start)
    return ac.ppo_loss(logits, values, actions, old_log_probs, old_values, adv, ret, L.clip, L.value_coef, L.entropy)[0]

  value, grads = jax.value_and_grad(loss)(params)
  model = torch_ppo.ActorCritic(spec, env.num_actions, 64, 16, "lstm")
  model.load_state_dict({**torch_ppo.state_dict_of(params), **torch_ppo.lstm_state_of(params["core"])})
  t = lambda x: torch.from_numpy(np.array(x))  # noqa: E731
  logits, values = model.unroll(
    {k: torch.from_numpy(v) for k, v in steps.items()}, t(prevs), (t(core[0]), t(core[1])), t(start)
  )
  t_loss = torch_ppo.ppo_loss(
    logits, values, t(actions).long(), t(old_log_probs), t(old_values), t(adv), t(ret), L.clip, L.value_coef, L.entropy
  )
  t_loss.backward()
  np.testing.assert_allclose(t_loss.item(), float(value), **TOL)
  expected = {**torch_ppo.state_dict_of(grads), **torch_ppo.lstm_state_of(grads["core"])}
  expected["core.bias_hh"] = expected["core.bias_ih"]  # the cell's two biases each get jaxnav's bias gradient
  for name, p in model.named_parameters():
    np.testing.assert_allclose(p.grad.numpy(), expected[name].numpy(), rtol=1e-4, atol=1e-6, err_msg=name)
  assert float(jnp.abs(grads["core"]["wh"]).max()) > 1e-6  # the recurrence does carry gradient

  fresh = torch_ppo.ActorCritic(spec, env.num_actions, 64, 16, "lstm").core
  assert not fresh.bias_hh.any() and fresh.bias_ih[64:128].eq(1).all() and not fresh.bias_ih[:64].any()
