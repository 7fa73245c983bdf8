"""The keys study's trainer: every agent's REINFORCE updates (with and without proxy-task pre-training) vmapped
in one jitted program, `make_trainer(cfg, spec) -> (init(key), run(state, n))` and `make_train` for the whole run."""

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim, semantics
from jaxnav.algos import reinforce
from jaxnav.fit import Learner
from jaxnav.layout import sample_layout
from jaxnav.spec import SceneSpec, placement_models, random_ruleset
from jaxnav.splits import held_out
from jaxnav.tasks.keys import env, policy
from jaxnav.tasks.keys import loss as loss_lib
from jaxnav.tasks.keys.config import KeysConfig


def agent_rules(spec: SceneSpec, cfg: KeysConfig) -> jnp.ndarray:
  """(A, T, F): each agent's hidden placement model (models repeated over initialisations)."""
  sp = cfg.splits
  models = placement_models(spec, range(sp.model_seed, sp.model_seed + cfg.models), sp.model_support)
  return jnp.asarray(np.repeat(models, cfg.inits, axis=0), jnp.float32)


def pick_house(key: jax.Array, houses):
  """One layout, uniformly, from a stacked pytree of houses."""
  n = jax.tree_util.tree_leaves(houses)[0].shape[0]
  return jax.tree_util.tree_map(lambda x: x[jax.random.randint(key, (), 0, n)], houses)


def make_agent_update(cfg: KeysConfig, spec: SceneSpec, sample_task: Callable):
  """update((params, opt_state, baseline), key, *data) -> (carry, curve): one Adam step of one agent on
  `episodes_per_update` episodes, each `sample_task(key, *data)`; the study samples them from the agent's
  houses, the bench from pre-sampled maps."""
  furniture_vec, target_vec = map(jnp.asarray, semantics.class_vectors(spec))

  def episode(params, key, baseline, data):
    k_task, k_pick = jax.random.split(key)
    task = sample_task(k_task, *data)
    logits = policy.logits(params, task, furniture_vec, target_vec)
    played = loss_lib.play(k_pick, logits, task)
    value = loss_lib.surrogate(logits, task, played, baseline, gamma=cfg.gamma, entropy=cfg.entropy)
    return value, played

  def batch_loss(params, key, baseline, data):
    values, played = jax.vmap(episode, in_axes=(None, 0, None, None))(
      params, jax.random.split(key, cfg.episodes_per_update), baseline, data
    )
    return values.mean(), (values.mean(), played)

  step = optim.step(batch_loss, optim.adam(cfg.lr))

  def update(carry, key, *data):
    params, opt_state, baseline = carry
    params, opt_state, (value, played) = step(params, opt_state, key, baseline, data)
    returns = jax.vmap(lambda p: reinforce.returns(p.reward, p.taken, cfg.gamma))(played)  # (E, K)
    baseline = loss_lib.moving_baseline(baseline, returns, played.taken, cfg.baseline_decay)
    curve = {
      "success": played.success.mean(),
      "steps": played.steps.mean(),
      "reward": returns[:, 0].mean(),
      "loss": value,
    }
    return (params, opt_state, baseline), curve

  return update


class TrainState(NamedTuple):
  """Every agent's training state (leading axis A) between chunks of updates; what a resumable checkpoint holds."""

  params: dict
  opt_state: dict
  baseline: jax.Array  # (A, K) per-pick return baseline
  houses: object  # (A, H, ...) Layout: each agent's training houses
  update_keys: jax.Array  # (A, U) PRNG keys: update u of an agent draws its episodes from update_keys[u]
  update: jax.Array  # () int32, updates done (the same for every agent)


def make_trainer(cfg: KeysConfig, spec: SceneSpec, pretrained: bool = False) -> Learner:
  """The study as init + resumable chunks of updates: vmap over agents of a scan over updates; `pretrained`:
  `cfg.pretrain_steps` proxy-task steps before REINFORCE."""
  furniture_vec = jnp.asarray(semantics.class_vectors(spec)[0])
  train_targets = jnp.asarray(~held_out(spec, cfg.splits.held_out_targets, 1))
  rules_all = agent_rules(spec, cfg)
  opt = optim.adam(cfg.lr)

  def house_task(key, houses, rules):
    k_house, k_task = jax.random.split(key)
    return env.sample_task(k_task, spec, rules, train_targets, house=pick_house(k_house, houses))

  agent_update = make_agent_update(cfg, spec, house_task)
  proxy_rules = jnp.asarray(random_ruleset(spec, cfg.pretrain_model_seed), jnp.float32)

  def proxy_loss(params, key):
    """Cross-entropy of the policy's pose distribution against 'connected to an instance of the query':
    −log Σ_{connected poses} π(pose). A softmax, as the policy's own, keeps the logits at its scale."""
    tasks = jax.vmap(lambda k: env.proxy_task(k, spec, proxy_rules))(jax.random.split(key, cfg.pretrain_batch))
    logits = jax.vmap(lambda t: policy.logits(params, t, furniture_vec, furniture_vec))(tasks)
    log_p = jax.nn.log_softmax(jnp.where(tasks.pose_mask, logits, -1e9), -1)
    return -jnp.mean(jax.nn.logsumexp(jnp.where(tasks.goal, log_p, -1e9), -1)), ()

  pre_opt = optim.adam(cfg.pretrain_lr)
  pre_step = optim.step(proxy_loss, pre_opt)

  def pretrain(params, key):
    def body(carry, k):
      p, s, _ = pre_step(*carry, k)
      return (p, s), None

    (params, _), _ = jax.lax.scan(body, (params, pre_opt.init(params)), jax.random.split(key, cfg.pretrain_steps))
    return params

  def init_agent(key, rules):
    k_init, k_houses, k_train, k_pre = jax.random.split(key, 4)
    houses = jax.vmap(lambda k: sample_layout(k, spec, rules, geodesic=False))(
      jax.random.split(k_houses, cfg.splits.houses)
    )
    params = policy.init(k_init, furniture_vec.shape[1])
    if pretrained and cfg.pretrain_steps:
      params = pretrain(params, k_pre)
    return TrainState(
      params,
      opt.init(params),
      jnp.zeros(env.MAX_PICKS),
      houses,
      jax.random.split(k_train, cfg.updates),
      jnp.zeros((), jnp.int32),
    )

  def init(key):
    return jax.vmap(init_agent, out_axes=TrainState(0, 0, 0, 0, 0, None))(jax.random.split(key, cfg.agents), rules_all)

  def run_agent(state: TrainState, rules, n: int):
    todo = state.update + jnp.arange(n)
    (params, opt_state, baseline), curves = jax.lax.scan(
      lambda carry, u: agent_update(carry, state.update_keys[u], state.houses, rules),
      (state.params, state.opt_state, state.baseline),
      todo,
    )
    return state._replace(params=params, opt_state=opt_state, baseline=baseline), curves

  def run(state: TrainState, n: int = cfg.updates):
    """The next `n` updates of every agent (n static, at most cfg.updates − state.update)."""
    axes = TrainState(0, 0, 0, 0, 0, None)
    state, curves = jax.vmap(lambda s, r: run_agent(s, r, n), in_axes=(axes, 0), out_axes=(axes, 0))(state, rules_all)
    return state._replace(update=state.update + n), curves

  return Learner(init, run)


def make_train(cfg: KeysConfig, spec: SceneSpec, pretrained: bool = False):
  """train(key) -> (params, houses, curves) for all agents at once: every update in one scan."""
  trainer = make_trainer(cfg, spec, pretrained)

  def train(key):
    state, curves = trainer.run(trainer.init(key), cfg.updates)
    return state.params, state.houses, curves

  return train
