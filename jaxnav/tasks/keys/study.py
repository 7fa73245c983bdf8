"""The keys study (Sünderhauf 2019): many GCN agents (models × initialisations) trained with REINFORCE at once.

`make_train(cfg, spec) -> train(key)` returns every agent's parameters and learning curves (`make_trainer`: the
same in resumable chunks); `evaluate` scores the GCN, random and oracle policies on the training houses, unseen
houses and held-out target classes.
"""

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim, semantics
from jaxnav.algos import reinforce
from jaxnav.layout import sample_layout
from jaxnav.spec import SceneSpec, placement_models, random_ruleset
from jaxnav.splits import held_out
from jaxnav.tasks.keys import env, policy
from jaxnav.tasks.keys import loss as loss_lib
from jaxnav.tasks.keys.config import KeysConfig

SPLITS = ("train_envs", "unseen_envs", "unseen_targets")
PAPER = {  # the keys paper, Tables 1, 2 and II: (success mean, success std, steps mean, steps std)
  ("train_envs", "random"): (0.33, 0.47, 5.00, 2.70),
  ("train_envs", "gcn"): (0.98, 0.13, 1.41, 1.03),
  ("train_envs", "gcn_pretrained"): (0.99, 0.09, 1.45, 1.09),
  ("train_envs", "oracle"): (0.99, 0.09, 1.66, 1.51),
  ("unseen_envs", "random"): (0.26, 0.44, 5.10, 2.89),
  ("unseen_envs", "gcn"): (0.92, 0.28, 2.39, 2.07),
  ("unseen_envs", "gcn_pretrained"): (0.96, 0.20, 2.02, 1.78),
  ("unseen_envs", "oracle"): (0.99, 0.12, 1.62, 1.49),
  ("unseen_targets", "random"): (0.25, 0.43, 5.14, 2.99),
  ("unseen_targets", "gcn"): (0.72, 0.45, 3.16, 2.54),
  ("unseen_targets", "gcn_pretrained"): (0.76, 0.43, 2.90, 2.44),
  ("unseen_targets", "oracle"): (0.97, 0.17, 1.89, 1.78),
}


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


class Trainer(NamedTuple):
  """init(key) -> TrainState; run(state, n) -> (state, curves {name: (A, n)}) with n static."""

  init: Callable
  run: Callable


def make_trainer(cfg: KeysConfig, spec: SceneSpec, pretrained: bool = False) -> Trainer:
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

  return Trainer(init, run)


def make_train(cfg: KeysConfig, spec: SceneSpec, pretrained: bool = False):
  """train(key) -> (params, houses, curves) for all agents at once: every update in one scan."""
  trainer = make_trainer(cfg, spec, pretrained)

  def train(key):
    state, curves = trainer.run(trainer.init(key), cfg.updates)
    return state.params, state.houses, curves

  return train


def make_evaluate(cfg: KeysConfig, spec: SceneSpec):
  """evaluate(key, trained, houses) -> {(split, policy): (success (A, E), steps (A, E), target class (A, E))}.

  `trained` is {name: (A, ...) parameters}; the policies are random, oracle and every trained set. Each episode
  (house, objects, target) is sampled once and met by every policy, so their numbers compare like for like.
  """
  furniture_vec, target_vec = map(jnp.asarray, semantics.class_vectors(spec))
  unseen = jnp.asarray(held_out(spec, cfg.splits.held_out_targets, 1))
  rules_all = agent_rules(spec, cfg)

  def one(key, trained, houses, rules, split):
    k_house, k_task, k_pick = jax.random.split(key, 3)
    if split == "train_envs":
      task = env.sample_task(k_task, spec, rules, ~unseen, house=pick_house(k_house, houses))
    else:
      task = env.sample_task(k_task, spec, rules, unseen if split == "unseen_targets" else ~unseen)
    logits = {"random": env.random_logits(task), "oracle": env.oracle_logits(task)}
    logits.update({name: policy.logits(p, task, furniture_vec, target_vec) for name, p in trained.items()})
    out = {}
    for name, lg in logits.items():
      _, _, _, success, steps = env.rollout(k_pick, lg, task)
      out[name] = success, steps, task.target
    return out

  def evaluate(key, trained, houses):
    out = {}
    for i, split in enumerate(SPLITS):
      per_agent = jax.vmap(
        lambda k, p, h, r: jax.vmap(lambda e: one(e, p, h, r, split))(jax.random.split(k, cfg.eval_episodes))
      )
      res = per_agent(jax.random.split(jax.random.fold_in(key, i), cfg.agents), trained, houses, rules_all)
      out.update({(split, name): v for name, v in res.items()})
    return out

  return jax.jit(evaluate)


def episodes_to_reach(curves: dict, cfg: KeysConfig, level: float = 0.9, window: int = 25):
  """Training episodes until the agents' mean success (moving average over `window` updates) reaches `level`."""
  success = np.asarray(curves["success"]).mean(0)
  window = min(window, success.size)
  smooth = np.convolve(success, np.ones(window) / window, mode="valid")
  hit = np.flatnonzero(smooth >= level)
  return int((hit[0] + window) * cfg.episodes_per_update) if hit.size else None


def random_expectation(key, cfg: KeysConfig, spec: SceneSpec) -> dict:
  """The random policy's analytic success, 1 − C(n−1, 10)/C(n, 10) = 10/n for n poses, averaged over houses."""
  rules = agent_rules(spec, cfg)
  unseen = jnp.asarray(held_out(spec, cfg.splits.held_out_targets, 1))

  def expect(k, r, targets):
    tasks = jax.vmap(lambda kk: env.sample_task(kk, spec, r, targets))(jax.random.split(k, cfg.eval_episodes))
    return jax.vmap(env.random_success_expectation)(tasks).mean()

  out = {}
  for i, (split, targets) in enumerate((("unseen_envs", ~unseen), ("unseen_targets", unseen))):
    per_agent = jax.jit(jax.vmap(lambda k, r: expect(k, r, targets)))(
      jax.random.split(jax.random.fold_in(key, i), cfg.agents), rules
    )
    out[split] = float(per_agent.mean())
  return out


def summarise(results) -> dict:
  """summary.json's body: per split and policy, success (its std over episodes and the 95 % half-width of the mean
  over agents) and steps (over successful episodes, as the paper)."""
  summary = {}
  for (split, name), (success, steps, _) in results.items():
    success, steps = np.asarray(success, float), np.asarray(steps, float)  # (A, E)
    found = steps[success > 0]
    per_agent = success.mean(1)  # the agents' spread: how far the mean may move with other agents
    summary.setdefault(split, {})[name] = {
      "success_mean": float(success.mean()),
      "success_std": float(success.std()),
      "success_ci95": float(1.96 * per_agent.std(ddof=1) / np.sqrt(per_agent.size)) if per_agent.size > 1 else None,
      "steps_mean": float(found.mean()) if found.size else None,
      "steps_std": float(found.std()) if found.size else None,
    }
  return summary


def classwise(results, spec: SceneSpec, cfg: KeysConfig) -> dict:
  """The keys paper's Fig. 6: {split: {policy: {target class: success}}} on unseen houses, trained and held-out targets
  (each split's own classes: a house that can host none of them keeps another target, and is left out here)."""
  out = {}
  unseen = held_out(spec, cfg.splits.held_out_targets, 1)
  for (split, name), (success, _, target) in results.items():
    if split == "train_envs":
      continue
    success, target = np.asarray(success, float).ravel(), np.asarray(target).ravel()
    own = unseen if split == "unseen_targets" else ~unseen
    out.setdefault(split, {})[name] = {
      spec.target_names[c]: float(success[target == c].mean()) for c in np.unique(target) if own[c]
    }
  return out
