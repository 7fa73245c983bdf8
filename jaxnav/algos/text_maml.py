"""text-MAML's study design, shared by every task that runs it: tasks are (placement model, target class) pairs,
drawn from the models and targets a scenario allows; the test scenarios; the four methods compared, each
adapted by Algorithm 2 from its own start. A task supplies its houses, its episodes and its loss."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.algos import maml
from jaxnav.config import option
from jaxnav.layout import categorical
from jaxnav.spec import SceneSpec, placement_models

METHODS = ("no_adapt", "finetune", "maml", "scratch")


@dataclasses.dataclass(frozen=True)
class Settings:
  """text-MAML's settings, the same in every task that runs it (a nested config: its fields are flags without a
  prefix); the defaults are the keys study's, a task's config names its own."""

  seeds: int = option(3, "independent repetitions of the whole study (one vmap)", min=1)
  train_models: int = option(8, "placement models (scene types) of meta-training", min=1)
  unseen_models: int = option(4, "new placement models (scene types) of the scenarios with an unseen one", min=1)
  unseen_model_seed: int = option(500, "unseen model k is random_ruleset(spec, seed + k)", min=0)
  iterations: int = option(300, "N: outer (meta) updates (text-MAML: 500)", min=1)
  meta_batch: int = option(16, "tasks per outer update (text-MAML: 5 per scene type)", min=1)
  trajectories: int = option(
    10, "K: episodes per inner step, per outer loss and per adaptation update (text-MAML: 20)", min=1
  )
  inner_steps: int = option(1, "inner SGD steps per task", min=1)
  inner_lr: float = option(0.5, "alpha: inner and adaptation SGD step")
  outer_lr: float = option(1e-3, "beta: outer Adam learning rate (also the plain agent's)")
  learn_inner_lr: bool = option(False, "meta-learn alpha per parameter array (distil-adapt's α per parameter set)")
  first_order: bool = option(False, "first-order MAML (no second derivatives)")
  adapt_updates: int = option(10, "Algorithm 2 updates per test task", min=0)
  eval_tasks: int = option(8, "test tasks per scenario (objnav: also the validation tasks of its grid)", min=1)
  task_episodes: int = option(
    100, "evaluation episodes per test task (objnav: greedy, before and after each update)", min=1
  )

  @property
  def episodes_per_update(self) -> int:
    """Episodes one outer update consumes: K per inner step and K for the outer loss, per task."""
    return self.meta_batch * self.trajectories * (self.inner_steps + 1)


def model_stack(spec: SceneSpec, first: int, n: int, unseen_first: int, unseen_n: int, support: str) -> np.ndarray:
  """(M, T, F) float32 placement models: the n meta-training ones (seeds first ..), then the unseen_n new ones."""
  seeds = [first + k for k in range(n)] + [unseen_first + k for k in range(unseen_n)]
  return placement_models(spec, seeds, support).astype(np.float32)


def scenarios(names: tuple, seen_model, unseen_target) -> dict:
  """{name: (models (M,), targets (T,)) bool}: an unseen target in seen houses, a trained target under new
  placement models, and both (`names` in that order)."""
  return {
    names[0]: (seen_model, unseen_target),
    names[1]: (~seen_model, ~unseen_target),
    names[2]: (~seen_model, unseen_target),
  }


def task_weights(hosts, models, targets) -> jax.Array:
  """(M, T) float32 weights of the tasks a scenario allows that some house holds; hosts (M, H, T) bool."""
  return (jnp.asarray(models)[:, None] & jnp.asarray(targets)[None, :] & hosts.any(1)).astype(jnp.float32)


def sample_tasks(key, weights, n: int) -> jax.Array:
  """(n, 2) int32 tasks (model, target) drawn uniformly among the non-zero (M, T) weights."""
  num_targets = weights.shape[1]
  flat = jax.vmap(lambda k: categorical(k, weights.reshape(-1)))(jax.random.split(key, n))
  return jnp.stack([flat // num_targets, flat % num_targets], -1).astype(jnp.int32)


def test_tasks(key, hosts, sets: dict, n: int) -> jax.Array:
  """(len(sets) · n, 2) the test tasks of every scenario in order, n each."""
  draws = [
    sample_tasks(jax.random.fold_in(key, i), task_weights(hosts, m, t), n) for i, (m, t) in enumerate(sets.values())
  ]
  return jnp.concatenate(draws)


def method_starts(plain, meta: dict, scratch, inner_lr: float):
  """Every method's (parameters, α) for Algorithm 2, stacked on a leading axis in METHODS' order: no_adapt is the
  plain agent with α = 0, finetune the plain agent, maml the meta-trained {"params", "lr"}, scratch a blank net."""
  base_lr = maml.inner_lr(plain, inner_lr, per="leaf")
  starts = {
    "no_adapt": (plain, jax.tree_util.tree_map(jnp.zeros_like, base_lr)),
    "finetune": (plain, base_lr),
    "maml": (meta["params"], meta["lr"]),
    "scratch": (scratch, base_lr),
  }
  return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[starts[m] for m in METHODS])


def by_scenario(results: dict, tasks, names: tuple, n: int) -> dict:
  """{scenario: {method: {field: (n, ...)}, "tasks": (n, 2)}} of {field: (methods, scenarios · n, ...)} results."""
  out = {}
  for i, scenario in enumerate(names):
    rows = slice(i * n, (i + 1) * n)
    out[scenario] = {m: {f: v[j, rows] for f, v in results.items()} for j, m in enumerate(METHODS)}
    out[scenario]["tasks"] = tasks[rows]
  return out
