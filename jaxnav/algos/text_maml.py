"""text-MAML's study design, shared by every task that runs it: tasks are (placement model, target class) pairs,
drawn from the models and targets a scenario allows; the test scenarios; the four methods compared, each
adapted by Algorithm 2 from its own start. A task supplies its houses, its episodes and its loss."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.algos import maml
from jaxnav.layout import categorical
from jaxnav.spec import SceneSpec, placement_models

METHODS = ("no_adapt", "finetune", "maml", "scratch")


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
