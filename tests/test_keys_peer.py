"""The keys bench's PyTorch peers compute what jaxnav's keys study computes: from the same parameters, map, pick
noise and baseline, the same logits, episode surrogate (entropy bonus included), gradients of every parameter and
next baseline, in both peers; and their Adam takes optim.adam's steps.

Parameters after Adam steps on real episodes are not compared: the gradient of f3's bias (a shift of every pose
logit, which the softmax ignores) is 0 up to float noise, and Adam scales noise to steps of ±lr."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import optim, semantics
from jaxnav.algos import reinforce
from jaxnav.bench import keys as bench
from jaxnav.spec import load_spec
from jaxnav.tasks.keys import env, policy
from jaxnav.tasks.keys import loss as loss_lib
from jaxnav.tasks.keys.config import KeysConfig

torch = pytest.importorskip("torch")  # a bench-only extra

# float32 on both sides, summed in different orders (one-hot matmuls vs gathers): a few ulp of the largest term
TOL = dict(rtol=1e-5, atol=1e-6)
TASK_FIELDS = ("node_class", "adj", "pose_mask", "goal", "target")


@pytest.fixture(scope="module")
def study():
  spec = load_spec()
  cfg = KeysConfig(models=1, inits=1, episodes_per_update=1)  # the bench's config, at its smallest
  pools = bench.make_pools(cfg, spec, 2, jax.random.key(0))
  vectors = tuple(map(jnp.asarray, semantics.class_vectors(spec)))
  agents = [policy.init(k, vectors[0].shape[1]) for k in jax.random.split(jax.random.key(1), 2)]
  return cfg, pools, jax_episode(cfg, vectors), agents, bench.torch_model(cfg, spec, pools.n_pose)


def jax_episode(cfg: KeysConfig, vectors):
  """value_and_grad of make_agent_update's per-episode loss (policy.logits, loss.play, loss.surrogate), with the
  logits and the played episode as aux."""

  def episode(params, task, key, baseline):
    logits = policy.logits(params, task, *vectors)
    played = loss_lib.play(key, logits, task)
    return loss_lib.surrogate(logits, task, played, baseline, gamma=cfg.gamma, entropy=cfg.entropy), (logits, played)

  return jax.jit(jax.value_and_grad(episode, has_aux=True))


def pool_task(pools, i: int) -> env.KeysTask:
  return jax.tree_util.tree_map(lambda x: x[0, i], pools)


def torch_task(task: env.KeysTask) -> dict:
  return {k: torch.from_numpy(np.array(getattr(task, k))) for k in TASK_FIELDS}


def torch_layout(tree) -> dict:
  """jaxnav's parameters (or gradients) as GCNPolicy's named parameters: Θ from Θᵀ, f1's halves joined, and
  nn.Linear's (out, in) weights."""
  f1, (f2, f3) = tree["f1"], tree["head"]
  arrays = {
    "theta": tree["theta_t"].T,
    "head.0.weight": jnp.concatenate([f1["w_z"], f1["w_t"]]).T,
    "head.0.bias": f1["b"],
    "head.2.weight": f2["w"].T,
    "head.2.bias": f2["b"],
    "head.4.weight": f3["w"].T,
    "head.4.bias": f3["b"],
  }
  return {k: torch.from_numpy(np.array(v)) for k, v in arrays.items()}


def torch_net(model, params):
  net = model.policy()
  net.load_state_dict(torch_layout(params))
  return net


def pick_uniform(key, n: int) -> torch.Tensor:
  """The uniform draws behind env.rollout's jax.random.gumbel(key, (n,)) ('low' mode: -log(-log(u)), u in
  [tiny, 1)), as the torch peers' pick noise."""
  u = jax.random.uniform(key, (n,), minval=jnp.finfo(jnp.float32).tiny, maxval=1.0)
  np.testing.assert_array_equal(-jnp.log(-jnp.log(u)), jax.random.gumbel(key, (n,)))
  return torch.from_numpy(np.array(u))


def assert_close(torch_value, jax_value):
  np.testing.assert_allclose(torch_value.detach().numpy(), np.asarray(jax_value), **TOL)


def test_logits_surrogate_and_gradients_match_jaxnav(study):
  """Eight episodes (two agents, two maps, zero and random baselines) of the loop peer's network and surrogate."""
  _, pools, episode, agents, model = study
  outcomes = set()
  for case, key in enumerate(jax.random.split(jax.random.key(2), 8)):
    params, task = agents[case % 2], pool_task(pools, case // 2 % 2)
    baseline = (
      jnp.zeros(env.MAX_PICKS) if case < 4 else jax.random.uniform(jax.random.fold_in(key, 1), (env.MAX_PICKS,))
    )
    (value, (logits, played)), grads = episode(params, task, key, baseline)

    net, t = torch_net(model, params), torch_task(task)
    t_logits = net(t["node_class"], t["adj"], t["target"])
    t_value, reward, taken = model.episode_loss(
      t_logits, t["pose_mask"], t["goal"], pick_uniform(key, len(t_logits)), torch.from_numpy(np.array(baseline))
    )
    t_value.backward()
    assert_close(t_logits, logits)
    np.testing.assert_array_equal(taken.numpy(), np.asarray(played.taken))  # the same picks, the same outcome
    np.testing.assert_array_equal(reward.numpy(), np.asarray(played.reward))
    assert_close(t_value, value)
    expected = torch_layout(grads)
    for name, p in net.named_parameters():
      assert_close(p.grad, expected[name])
    outcomes.add(bool(played.success))
  assert outcomes == {True, False}  # both kinds of episode: cut at the success, and all 10 picks


def test_both_peers_update_steps_match_the_study(study):
  """One update of each peer (the loop's `update`, torch.func's `stacked_update`) of two agents, each with its own
  map, pick noise and baseline: the gradients they step with and the next baselines are the study's."""
  cfg, pools, episode, agents, model = study
  keys, maps = jax.random.split(jax.random.key(3), 2), (0, 1)
  baselines = jax.random.uniform(jax.random.key(4), (2, env.MAX_PICKS))
  expected_grads, expected_baselines = [], []
  for params, i, key, baseline in zip(agents, maps, keys, baselines):
    (_, (_, played)), grads = episode(params, pool_task(pools, i), key, baseline)
    returns = reinforce.returns(played.reward, played.taken, cfg.gamma)  # as make_agent_update, one episode
    expected_baselines.append(loss_lib.moving_baseline(baseline, returns[None], played.taken[None], cfg.baseline_decay))
    expected_grads.append(torch_layout(grads))

  tasks = [torch_task(pool_task(pools, i)) for i in maps]
  uniform = torch.stack([pick_uniform(k, pools.adj.shape[-1]) for k in keys])
  torch_baselines = torch.from_numpy(np.array(baselines))
  layouts = [torch_layout(p) for p in agents]
  stacked = {k: torch.stack([layout[k] for layout in layouts]).requires_grad_() for k in layouts[0]}
  stacked_baseline = model.stacked_update(
    stacked,
    bench.torch_adam(stacked.values(), cfg.lr, bench.TORCH_ADAM["vmap"]),
    {k: torch.stack([t[k] for t in tasks]) for k in TASK_FIELDS},
    uniform,
    torch_baselines,
  )
  for a, params in enumerate(agents):
    net = torch_net(model, params)
    opt = bench.torch_adam(net.parameters(), cfg.lr, bench.TORCH_ADAM["loop"])
    baseline = model.update(net, opt, tasks[a], uniform[a], torch_baselines[a])
    for name, p in net.named_parameters():  # the gradients each step used are left in .grad
      assert_close(p.grad, expected_grads[a][name])
      assert_close(stacked[name].grad[a], expected_grads[a][name])
    assert_close(baseline, expected_baselines[a])
    assert_close(stacked_baseline[a], expected_baselines[a])


@pytest.mark.parametrize("variant", sorted(bench.ADAM_FLAGS))
def test_every_torch_adam_variant_is_optim_adam(study, variant):
  """Fed the same gradients, each torch.optim.Adam implementation the peers may use takes optim.adam's steps."""
  cfg, _, _, agents, model = study
  params, adam = agents[0], optim.adam(cfg.lr)
  state, net = adam.init(params), torch_net(model, params)
  opt = bench.torch_adam(net.parameters(), cfg.lr, variant)
  for key in jax.random.split(jax.random.key(5), 3):
    grads = jax.tree_util.tree_map(lambda x: 0.1 * jax.random.normal(key, x.shape), params)
    params, state = adam.update(grads, state, params)
    torch_grads = torch_layout(grads)
    for name, p in net.named_parameters():
      p.grad = torch_grads[name]
    opt.step()
  expected = torch_layout(params)
  for name, p in net.named_parameters():
    assert_close(p, expected[name])
