"""Seed 000's study: many GCN agents (placement models × initialisations) trained with REINFORCE in one program.

`make_train(cfg, spec) -> train(key)` returns every agent's parameters and learning curves (`make_trainer`: the
same in resumable chunks); `evaluate` scores the GCN, random and oracle policies on the training houses, unseen
houses and held-out target classes.
"""
import dataclasses
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim, semantics
from jaxnav.agents import keys_gcn
from jaxnav.algos import reinforce
from jaxnav.envs import keys
from jaxnav.layout import sample_layout
from jaxnav.spec import SceneSpec, SpecError, random_ruleset

SPLITS = ("train_envs", "unseen_envs", "unseen_targets")
PAPER = {  # seed 000, Tables 1, 2 and II: (success mean, success std, steps mean, steps std)
    ("train_envs", "random"): (0.33, 0.47, 5.00, 2.70), ("train_envs", "gcn"): (0.98, 0.13, 1.41, 1.03),
    ("train_envs", "gcn_pretrained"): (0.99, 0.09, 1.45, 1.09), ("train_envs", "oracle"): (0.99, 0.09, 1.66, 1.51),
    ("unseen_envs", "random"): (0.26, 0.44, 5.10, 2.89), ("unseen_envs", "gcn"): (0.92, 0.28, 2.39, 2.07),
    ("unseen_envs", "gcn_pretrained"): (0.96, 0.20, 2.02, 1.78), ("unseen_envs", "oracle"): (0.99, 0.12, 1.62, 1.49),
    ("unseen_targets", "random"): (0.25, 0.43, 5.14, 2.99), ("unseen_targets", "gcn"): (0.72, 0.45, 3.16, 2.54),
    ("unseen_targets", "gcn_pretrained"): (0.76, 0.43, 2.90, 2.44),
    ("unseen_targets", "oracle"): (0.97, 0.17, 1.89, 1.78),
}


@dataclasses.dataclass(frozen=True)
class KeysConfig:
  """The study's settings; derived sizes are properties, never stored."""
  models: int = 20                 # hidden placement models, each a random_ruleset (seed 000 uses 20)
  inits: int = 10                  # network initialisations per model (seed 000 uses 10)
  episodes: int = 1000             # training episodes per agent (seed 000: 1,000)
  episodes_per_update: int = 2     # REINFORCE batch per Adam step (seed 000: 1; see eval/keys/README.md)
  lr: float = 2e-3                 # Adam (seed 000: 1e-4 — far slower here)
  gamma: float = 0.0               # picks do not change the map: each pick's own reward is its exact credit
  baseline_decay: float = 0.9      # the per-pick baseline is a moving average of returns over updates
  entropy: float = 0.3             # bonus on the first pick's entropy: keeps confidently wrong picks correctable
  houses: int = 32                 # training houses per agent (targets re-placed every episode)
  # target classes never trained on (the unseen_targets split): one per semantic group of seed 000's rules,
  # so each has trained siblings near the same furniture (fork, milk, t-shirt, glasses)
  held_out_targets: tuple = ("spoon", "juice", "socks", "keys")
  eval_episodes: int = 250         # per agent, split and policy
  embodied_agents: int = 20        # the embodied check drives the MJX robot for the first agents' picks,
  embodied_episodes: int = 10      # this many unseen houses each (0: skip it)
  model_seed: int = 0              # placement model k is random_ruleset(spec, model_seed + k, ...)
  model_support: str = "keys"      # rule set whose target→landmark pairs every model keeps; "" = random pairs
  pretrain_steps: int = 0          # proxy-task (supervised) steps before REINFORCE; 0 = none
  pretrain_batch: int = 8
  pretrain_lr: float = 1e-3
  pretrain_model_seed: int = 1000  # the proxy task's houses come from a different placement model

  @property
  def agents(self) -> int:
    return self.models * self.inits

  @property
  def updates(self) -> int:
    return self.episodes // self.episodes_per_update


def held_out(spec: SceneSpec, cfg: KeysConfig) -> np.ndarray:
  """(T,) bool: the `held_out_targets` classes, never trained on."""
  unknown = sorted(set(cfg.held_out_targets) - set(spec.target_names))
  if unknown:
    raise SpecError(f"held-out target {unknown[0]!r} is not a target class of this spec")
  mask = np.isin(spec.target_names, cfg.held_out_targets)
  if not 1 <= mask.sum() < spec.num_targets:
    raise SpecError(f"held-out targets must be 1..{spec.num_targets - 1} classes, got {int(mask.sum())}")
  return mask


def placement_models(spec: SceneSpec, seeds, support: str) -> np.ndarray:
  """(M, T, F): random_ruleset of each seed, keeping rule set `support`'s target→landmark pairs ('' = random)."""
  mask = spec.ruleset(support) > 0 if support else None
  return np.stack([random_ruleset(spec, s, support=mask) for s in seeds])


def agent_rules(spec: SceneSpec, cfg: KeysConfig) -> jnp.ndarray:
  """(A, T, F): each agent's hidden placement model (models repeated over initialisations)."""
  models = placement_models(spec, range(cfg.model_seed, cfg.model_seed + cfg.models), cfg.model_support)
  return jnp.asarray(np.repeat(models, cfg.inits, axis=0), jnp.float32)


def pick_house(key: jax.Array, houses):
  """One layout, uniformly, from a stacked pytree of houses."""
  n = jax.tree_util.tree_leaves(houses)[0].shape[0]
  return jax.tree_util.tree_map(lambda x: x[jax.random.randint(key, (), 0, n)], houses)


def episode_loss(cfg: KeysConfig, logits: jax.Array, task: keys.KeysTask, key: jax.Array, baseline: jax.Array):
  """One episode from `logits` (N,): its REINFORCE surrogate with the entropy bonus, and (success, steps,
  returns (K,), taken (K,)). Reward 1 at the pick that finds the target."""
  _, log_probs, taken, success, steps = keys.rollout(key, logits, task)
  reward = jnp.where(success & (jnp.arange(keys.MAX_PICKS) == steps - 1), 1.0, 0.0)  # (K,)
  loss, _ = reinforce.loss(log_probs, reward, taken, gamma=cfg.gamma, baseline=baseline)
  loss = loss - cfg.entropy * reinforce.entropy(logits, task.pose_mask)
  return loss, (success, steps, reinforce.returns(reward, taken, cfg.gamma), taken)


def update_baseline(cfg: KeysConfig, baseline: jax.Array, ret: jax.Array, taken: jax.Array) -> jax.Array:
  """(K,) E[return from pick t | pick t taken], a moving average over updates of a batch's (E, K) returns."""
  if not cfg.baseline_decay:
    return baseline
  seen = jnp.sum(ret, 0) / jnp.maximum(jnp.sum(taken, 0), 1)
  decay = jnp.where(jnp.any(taken, 0), cfg.baseline_decay, 1.0)  # picks no episode reached keep theirs
  return decay * baseline + (1 - decay) * seen


class TrainState(NamedTuple):
  """Every agent's training state (leading axis A) between chunks of updates; what a resumable checkpoint holds."""
  params: dict
  opt_state: dict
  baseline: jax.Array     # (A, K) per-pick return baseline
  houses: object          # (A, H, ...) Layout: each agent's training houses
  update_keys: jax.Array  # (A, U) PRNG keys: update u of an agent draws its episodes from update_keys[u]
  update: jax.Array       # () int32, updates done (the same for every agent)


class Trainer(NamedTuple):
  """init(key) -> TrainState; run(state, n) -> (state, curves {name: (A, n)}) with n static."""
  init: Callable
  run: Callable


def make_trainer(cfg: KeysConfig, spec: SceneSpec) -> Trainer:
  """The study as init + resumable chunks of updates: vmap over agents of a scan over updates."""
  furniture_vec, target_vec = map(jnp.asarray, semantics.class_vectors(spec))
  train_targets = jnp.asarray(~held_out(spec, cfg))
  rules_all = agent_rules(spec, cfg)
  opt = optim.adam(cfg.lr)

  def house_episode_loss(params, key, houses, rules, baseline):
    k_house, k_task, k_pick = jax.random.split(key, 3)
    task = keys.sample_task(k_task, spec, rules, train_targets, house=pick_house(k_house, houses))
    return episode_loss(cfg, keys_gcn.logits(params, task, furniture_vec, target_vec), task, k_pick, baseline)

  def batch_loss(params, key, houses, rules, baseline):
    loss, aux = jax.vmap(house_episode_loss, in_axes=(None, 0, None, None, None))(
        params, jax.random.split(key, cfg.episodes_per_update), houses, rules, baseline)
    return loss.mean(), (loss.mean(),) + aux

  proxy_rules = jnp.asarray(random_ruleset(spec, cfg.pretrain_model_seed), jnp.float32)
  pre_opt = optim.adam(cfg.pretrain_lr)

  def proxy_loss(params, key):
    """Cross-entropy of the policy's pose distribution against 'connected to an instance of the query':
    −log Σ_{connected poses} π(pose). A softmax, as the policy's own, keeps the logits at its scale."""
    tasks = jax.vmap(lambda k: keys.proxy_task(k, spec, proxy_rules))(jax.random.split(key, cfg.pretrain_batch))
    logits = jax.vmap(lambda t: keys_gcn.logits(params, t, furniture_vec, furniture_vec))(tasks)
    log_p = jax.nn.log_softmax(jnp.where(tasks.pose_mask, logits, -1e9), -1)
    return -jnp.mean(jax.nn.logsumexp(jnp.where(tasks.goal, log_p, -1e9), -1))

  def pretrain(params, key):
    def step(carry, k):
      p, s = carry
      p, s = pre_opt.update(jax.grad(proxy_loss)(p, k), s, p)
      return (p, s), None
    (params, _), _ = jax.lax.scan(step, (params, pre_opt.init(params)), jax.random.split(key, cfg.pretrain_steps))
    return params

  def init_agent(key, rules):
    k_init, k_houses, k_train, k_pre = jax.random.split(key, 4)
    houses = jax.vmap(lambda k: sample_layout(k, spec, rules, geodesic=False))(jax.random.split(k_houses, cfg.houses))
    params = keys_gcn.init(k_init, furniture_vec.shape[1])
    if cfg.pretrain_steps:
      params = pretrain(params, k_pre)
    return TrainState(params, opt.init(params), jnp.zeros(keys.MAX_PICKS), houses,
                      jax.random.split(k_train, cfg.updates), jnp.zeros((), jnp.int32))

  def init(key):
    return jax.vmap(init_agent, out_axes=TrainState(0, 0, 0, 0, 0, None))(jax.random.split(key, cfg.agents),
                                                                            rules_all)

  def run_agent(state: TrainState, rules, n: int):
    def update(carry, u):
      params, opt_state, baseline = carry
      grads, (loss, success, steps, ret, taken) = jax.grad(batch_loss, has_aux=True)(
          params, state.update_keys[u], state.houses, rules, baseline)
      params, opt_state = opt.update(grads, opt_state, params)
      baseline = update_baseline(cfg, baseline, ret, taken)
      curve = {"success": success.mean(), "steps": steps.mean(), "reward": ret[:, 0].mean(), "loss": loss}
      return (params, opt_state, baseline), curve

    todo = state.update + jnp.arange(n)
    (params, opt_state, baseline), curves = jax.lax.scan(
        update, (state.params, state.opt_state, state.baseline), todo)
    return state._replace(params=params, opt_state=opt_state, baseline=baseline), curves

  def run(state: TrainState, n: int = cfg.updates):
    """The next `n` updates of every agent (n static, at most cfg.updates − state.update)."""
    axes = TrainState(0, 0, 0, 0, 0, None)
    state, curves = jax.vmap(lambda s, r: run_agent(s, r, n), in_axes=(axes, 0), out_axes=(axes, 0))(
        state, rules_all)
    return state._replace(update=state.update + n), curves

  return Trainer(init, run)


def make_train(cfg: KeysConfig, spec: SceneSpec):
  """train(key) -> (params, houses, curves) for all agents at once: every update in one scan."""
  trainer = make_trainer(cfg, spec)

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
  unseen = jnp.asarray(held_out(spec, cfg))
  rules_all = agent_rules(spec, cfg)

  def one(key, trained, houses, rules, split):
    k_house, k_task, k_pick = jax.random.split(key, 3)
    if split == "train_envs":
      task = keys.sample_task(k_task, spec, rules, ~unseen, house=pick_house(k_house, houses))
    else:
      task = keys.sample_task(k_task, spec, rules, unseen if split == "unseen_targets" else ~unseen)
    logits = {"random": keys.random_logits(task), "oracle": keys.oracle_logits(task)}
    logits.update({name: keys_gcn.logits(p, task, furniture_vec, target_vec) for name, p in trained.items()})
    out = {}
    for name, lg in logits.items():
      _, _, _, success, steps = keys.rollout(k_pick, lg, task)
      out[name] = success, steps, task.target
    return out

  def evaluate(key, trained, houses):
    out = {}
    for i, split in enumerate(SPLITS):
      per_agent = jax.vmap(lambda k, p, h, r: jax.vmap(lambda e: one(e, p, h, r, split))(
          jax.random.split(k, cfg.eval_episodes)))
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
  unseen = jnp.asarray(held_out(spec, cfg))
  def expect(k, r, targets):
    tasks = jax.vmap(lambda kk: keys.sample_task(kk, spec, r, targets))(jax.random.split(k, cfg.eval_episodes))
    return jax.vmap(keys.random_success_expectation)(tasks).mean()
  out = {}
  for i, (split, targets) in enumerate((("unseen_envs", ~unseen), ("unseen_targets", unseen))):
    per_agent = jax.jit(jax.vmap(lambda k, r: expect(k, r, targets)))(jax.random.split(jax.random.fold_in(key, i),
                                                                                        cfg.agents), rules)
    out[split] = float(per_agent.mean())
  return out


def summarise(results) -> dict:
  """summary.json's body: per split and policy, success and steps (steps over successful episodes, as seed 000)."""
  summary = {}
  for (split, policy), (success, steps, _) in results.items():
    success, steps = np.asarray(success, float), np.asarray(steps, float)
    found = steps[success > 0]
    summary.setdefault(split, {})[policy] = {
        "success_mean": float(success.mean()), "success_std": float(success.std()),
        "steps_mean": float(found.mean()) if found.size else None,
        "steps_std": float(found.std()) if found.size else None}
  return summary


def classwise(results, spec: SceneSpec, cfg: KeysConfig) -> dict:
  """Seed 000 Fig. 6: {split: {policy: {target class: success}}} on unseen houses, trained and held-out targets
  (each split's own classes: a house that can host none of them keeps another target, and is left out here)."""
  out = {}
  unseen = held_out(spec, cfg)
  for (split, policy), (success, _, target) in results.items():
    if split == "train_envs":
      continue
    success, target = np.asarray(success, float).ravel(), np.asarray(target).ravel()
    own = unseen if split == "unseen_targets" else ~unseen
    out.setdefault(split, {})[policy] = {spec.target_names[c]: float(success[target == c].mean())
                                         for c in np.unique(target) if own[c]}
  return out
