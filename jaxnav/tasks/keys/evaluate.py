"""The keys study's evaluation: GCN, random (never repeating) and oracle policies on the training houses, unseen
houses and held-out targets; the summary, the classwise figures and the random policy's analytic expectation."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import semantics
from jaxnav.spec import SceneSpec
from jaxnav.splits import held_out
from jaxnav.tasks.keys import env, policy
from jaxnav.tasks.keys.config import KeysConfig
from jaxnav.tasks.keys.trainer import agent_rules, pick_house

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
