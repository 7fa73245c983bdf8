"""Seed 000's study: many GCN agents (placement models × initialisations) trained with REINFORCE in one program.

`make_train(cfg, spec) -> train(key)` returns every agent's parameters and learning curves; `evaluate` scores
the GCN, random and oracle policies on the training houses, unseen houses and held-out target classes.
"""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim, semantics
from jaxnav.agents import keys_gcn
from jaxnav.algos import reinforce
from jaxnav.envs import keys
from jaxnav.layout import sample_layout
from jaxnav.spec import SceneSpec, random_ruleset

SPLITS = ("train_envs", "unseen_envs", "unseen_targets")
POLICIES = ("random", "oracle", "gcn")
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
  episodes: int = 8000             # training episodes per agent
  episodes_per_update: int = 8     # REINFORCE batch; 1 is seed 000's setting but plateaus here (see README)
  lr: float = 3e-3                 # Adam
  gamma: float = 0.0               # picks do not change the map: each pick's own reward is its exact credit
  houses: int = 32                 # training houses per agent (targets re-placed every episode)
  held_out_targets: int = 4        # target classes never trained on, for the unseen_targets split
  eval_episodes: int = 250         # per agent, split and policy
  model_seed: int = 0              # placement model k is random_ruleset(spec, model_seed + k)
  pretrain_steps: int = 0          # proxy-task (supervised) steps before REINFORCE; 0 = none
  pretrain_batch: int = 32
  pretrain_lr: float = 1e-3
  pretrain_model_seed: int = 1000  # the proxy task's houses come from a different placement model

  @property
  def agents(self) -> int:
    return self.models * self.inits

  @property
  def updates(self) -> int:
    return self.episodes // self.episodes_per_update


def held_out(spec: SceneSpec, cfg: KeysConfig) -> np.ndarray:
  """(T,) bool: the last `held_out_targets` target classes are never trained on."""
  mask = np.zeros(spec.num_targets, bool)
  mask[spec.num_targets - cfg.held_out_targets:] = True
  return mask


def agent_rules(spec: SceneSpec, cfg: KeysConfig) -> jnp.ndarray:
  """(A, T, F): each agent's hidden placement model (models repeated over initialisations)."""
  models = np.stack([random_ruleset(spec, cfg.model_seed + k) for k in range(cfg.models)])
  return jnp.asarray(np.repeat(models, cfg.inits, axis=0), jnp.float32)


def pick_house(key: jax.Array, houses):
  """One layout, uniformly, from a stacked pytree of houses."""
  n = jax.tree_util.tree_leaves(houses)[0].shape[0]
  return jax.tree_util.tree_map(lambda x: x[jax.random.randint(key, (), 0, n)], houses)


def make_train(cfg: KeysConfig, spec: SceneSpec):
  """train(key) -> (params, curves) for all agents at once: vmap over agents of a scan over updates."""
  furniture_vec, target_vec = map(jnp.asarray, semantics.class_vectors(spec))
  train_targets = jnp.asarray(~held_out(spec, cfg))
  rules_all = agent_rules(spec, cfg)
  opt = optim.adam(cfg.lr)

  def episode_loss(params, key, houses, rules):
    k_house, k_task, k_pick = jax.random.split(key, 3)
    house = pick_house(k_house, houses)
    task = keys.sample_task(k_task, spec, rules, train_targets, house=house)
    logits = keys_gcn.logits(params, task, furniture_vec, target_vec)
    _, log_probs, taken, success, steps = keys.rollout(k_pick, logits, task)
    reward = jnp.where(success & (jnp.arange(keys.MAX_PICKS) == steps - 1), 1.0, 0.0)  # (K,)
    loss, _ = reinforce.loss(log_probs, reward, taken, gamma=cfg.gamma, baseline=0.0)
    return loss, (success, steps, reward.sum())

  def batch_loss(params, key, houses, rules):
    loss, aux = jax.vmap(episode_loss, in_axes=(None, 0, None, None))(
        params, jax.random.split(key, cfg.episodes_per_update), houses, rules)
    return loss.mean(), aux

  proxy_rules = jnp.asarray(random_ruleset(spec, cfg.pretrain_model_seed), jnp.float32)
  pre_opt = optim.adam(cfg.pretrain_lr)

  def proxy_loss(params, key):
    """Binary cross-entropy of each pose node's logit against 'connected to an instance of the query'."""
    tasks = jax.vmap(lambda k: keys.proxy_task(k, spec, proxy_rules))(jax.random.split(key, cfg.pretrain_batch))
    logits = jax.vmap(lambda t: keys_gcn.logits(params, t, furniture_vec, furniture_vec))(tasks)
    bce = jnp.logaddexp(0.0, logits) - tasks.goal * logits
    return jnp.sum(jnp.where(tasks.pose_mask, bce, 0.0)) / tasks.pose_mask.sum()

  def pretrain(params, key):
    def step(carry, k):
      p, s = carry
      p, s = pre_opt.update(jax.grad(proxy_loss)(p, k), s, p)
      return (p, s), None
    (params, _), _ = jax.lax.scan(step, (params, pre_opt.init(params)), jax.random.split(key, cfg.pretrain_steps))
    return params

  def train_agent(key, rules):
    k_init, k_houses, k_train, k_pre = jax.random.split(key, 4)
    houses = jax.vmap(lambda k: sample_layout(k, spec, rules, geodesic=False))(jax.random.split(k_houses, cfg.houses))
    params = keys_gcn.init(k_init, furniture_vec.shape[1])
    if cfg.pretrain_steps:
      params = pretrain(params, k_pre)

    def update(carry, k):
      params, opt_state = carry
      grads, (success, steps, reward) = jax.grad(batch_loss, has_aux=True)(params, k, houses, rules)
      params, opt_state = opt.update(grads, opt_state, params)
      curve = {"success": success.mean(), "steps": steps.mean(), "reward": reward.mean()}
      return (params, opt_state), curve

    (params, _), curves = jax.lax.scan(update, (params, opt.init(params)), jax.random.split(k_train, cfg.updates))
    return params, houses, curves

  def train(key):
    return jax.vmap(train_agent)(jax.random.split(key, cfg.agents), rules_all)
  return train


def make_evaluate(cfg: KeysConfig, spec: SceneSpec, policies_to_run: tuple = POLICIES, gcn_name: str = "gcn"):
  """evaluate(key, params, houses) -> {(split, policy): (success (A, E), steps (A, E))}.

  The same key gives the same episodes, so two parameter sets are compared on identical houses and targets.
  """
  furniture_vec, target_vec = map(jnp.asarray, semantics.class_vectors(spec))
  unseen = jnp.asarray(held_out(spec, cfg))
  rules_all = agent_rules(spec, cfg)
  policies = {"random": lambda p, t: keys.random_logits(t), "oracle": lambda p, t: keys.oracle_logits(t),
              "gcn": lambda p, t: keys_gcn.logits(p, t, furniture_vec, target_vec)}

  def one(key, params, houses, rules, split, policy):
    k_house, k_task, k_pick = jax.random.split(key, 3)
    if split == "train_envs":
      house = pick_house(k_house, houses)
      task = keys.sample_task(k_task, spec, rules, ~unseen, house=house)
    else:
      task = keys.sample_task(k_task, spec, rules, unseen if split == "unseen_targets" else ~unseen)
    _, _, _, success, steps = keys.rollout(k_pick, policies[policy](params, task), task)
    return success, steps

  def evaluate(key, params, houses):
    out = {}
    for i, split in enumerate(SPLITS):
      k = jax.random.fold_in(key, i)  # every policy of a split meets the same episodes
      for policy in policies_to_run:
        per_agent = jax.vmap(lambda kk, p, h, r: jax.vmap(lambda e: one(e, p, h, r, split, policy))(
            jax.random.split(kk, cfg.eval_episodes)))
        name = gcn_name if policy == "gcn" else policy
        out[split, name] = per_agent(jax.random.split(k, cfg.agents), params, houses, rules_all)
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
  for (split, policy), (success, steps) in results.items():
    success, steps = np.asarray(success, float), np.asarray(steps, float)
    found = steps[success > 0]
    summary.setdefault(split, {})[policy] = {
        "success_mean": float(success.mean()), "success_std": float(success.std()),
        "steps_mean": float(found.mean()) if found.size else None,
        "steps_std": float(found.std()) if found.size else None}
  return summary
