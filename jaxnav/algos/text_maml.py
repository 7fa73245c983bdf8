"""text-MAML's study, shared by every task that runs it: tasks are (placement model, target class) pairs drawn
from the models and targets a scenario allows; Algorithm 1 meta-trains beside a plain agent on as many episodes;
Algorithm 2 adapts each of the four methods from its own start on the three scenarios' test tasks; the summary,
and its paired verdicts (its table: jaxnav.tables).

A task supplies its houses and three functions: `sample(key, task, n)` draws a batch of n episodes of a task (a
pytree of arrays), `loss(params, batch)` -> (value, {"success", ...}) is the policy-gradient loss of a batch, and
`score(params, key, task)` -> {field: ()} scores a policy on the evaluation episodes `key` draws (the same
episodes for every call with that key). Every function here is pure: bind them with functools.partial and vmap
over seeds and grid points."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim
from jaxnav.algos import maml
from jaxnav.config import option
from jaxnav.layout import categorical
from jaxnav.spec import SceneSpec, placement_models
from jaxnav.stats import mean_ci, paired, verdict

METHODS = ("no_adapt", "finetune", "maml", "scratch")
CURVES = ("inner_success", "outer_success", "plain_success")  # train's curves: MAML before/after the inner step, plain
ADAPTERS = ("maml", "finetune")  # the primary claims: each one's adaptation, after − before, within its own start
GOAL = 0.05  # a primary claim's 95 % half-width goal: wider and holding 0, the verdict says underpowered
RIVALS = ("no_adapt", "finetune", "scratch")  # MAML's paired claims, against each
REPORTED = {  # what the claim against each rival rests on
  "no_adapt": "text-MAML Table 1 / §IV: adapting beats not",
  "finetune": "MAML (Finn et al.): a meta-learnt start adapts faster",
  "scratch": "text-MAML Table 1: a blank model does not learn the task in a few updates",
}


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
  adapt_updates: int = option(10, "Algorithm 2 updates per test task (with a validation score: the cap)", min=0)
  score_every: int = option(1, "Algorithm 2's updates between two scores of the policy", min=1)
  eval_tasks: int = option(8, "test tasks per scenario (objnav: also the validation tasks of its grid)", min=1)
  task_episodes: int = option(
    100, "evaluation episodes per test task, scored before the first adaptation update and every --score-every", min=1
  )

  @property
  def episodes_per_update(self) -> int:
    """Episodes one outer update consumes: K per inner step and K for the outer loss, per task."""
    return self.meta_batch * self.trajectories * (self.inner_steps + 1)


def settings_error(tm: Settings) -> str | None:
  """The first impossible combination of Settings, as one line (None: none)."""
  if tm.adapt_updates % tm.score_every:
    return f"--score-every {tm.score_every} does not divide --adapt-updates {tm.adapt_updates}"
  return None


def model_stack(spec: SceneSpec, first: int, n: int, unseen_first: int, unseen_n: int, support: str) -> np.ndarray:
  """(M, T, F) float32 placement models: the n meta-training ones (seeds first ..), then the unseen_n new ones."""
  seeds = [first + k for k in range(n)] + [unseen_first + k for k in range(unseen_n)]
  return placement_models(spec, seeds, support).astype(np.float32)


def seen_models(tm: Settings) -> np.ndarray:
  """(M,) bool: the meta-training models among model_stack's M (they come first)."""
  return np.arange(tm.train_models + tm.unseen_models) < tm.train_models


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


def method_starts(plain, meta: dict, scratch, inner_lr, maml_lr=None):
  """Every method's (parameters, α) for Algorithm 2, stacked on a leading axis in METHODS' order: no_adapt is the
  plain agent with α = 0, finetune the plain agent and scratch a blank net with α = inner_lr, maml the meta-trained
  {"params", "lr"} (or α = maml_lr, where it was chosen on validation); the α's may be traced."""
  base_lr = maml.inner_lr(plain, inner_lr, per="leaf")
  meta_lr = meta["lr"] if maml_lr is None else maml.inner_lr(meta["params"], maml_lr, per="leaf")
  starts = {
    "no_adapt": (plain, jax.tree_util.tree_map(jnp.zeros_like, base_lr)),
    "finetune": (plain, base_lr),
    "maml": (meta["params"], meta_lr),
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


# --- Algorithm 1: meta-training, beside the plain agent


def meta_batch(tm: Settings, sample, weights, key, n: int):
  """n tasks drawn by `weights` and their loss batches: (tasks (n, 2), inner (n, inner_steps, ...) K episodes
  each, outer (n, ...) K fresh episodes each)."""
  k_task, k_inner, k_outer = jax.random.split(key, 3)
  tasks = sample_tasks(k_task, weights, n)
  inner = jax.vmap(
    lambda kk, t: jax.vmap(lambda k3: sample(k3, t, tm.trajectories))(jax.random.split(kk, tm.inner_steps))
  )(jax.random.split(k_inner, n), tasks)
  outer = jax.vmap(lambda kk, t: sample(kk, t, tm.trajectories))(jax.random.split(k_outer, n), tasks)
  return tasks, inner, outer


def meta_step(tm: Settings, loss, sample, opt, weights, carry, key):
  """One outer update of meta = {"params", "lr"} with `opt` on a meta-batch of tasks adapted with `inner_steps` SGD
  steps: ((meta, opt_state), key) -> ((meta, opt_state), {"inner_success", "outer_success"})."""
  update = maml.make_meta_update(loss, opt, first_order=tm.first_order, learn_lr=tm.learn_inner_lr)
  meta, state = carry
  _, inner, outer = meta_batch(tm, sample, weights, key, tm.meta_batch)
  meta, state, metrics = update(meta, state, inner, outer)
  return (meta, state), {
    "inner_success": metrics["inner"]["success"][:, 0].mean(),
    "outer_success": metrics["outer"]["success"].mean(),
  }


def plain_step(tm: Settings, loss, sample, opt, weights, carry, key):
  """One update of the plain agent with `opt` on tasks of the same kind and as many episodes as a meta-update
  consumes: ((params, opt_state), key) -> ((params, opt_state), success)."""
  per_task = tm.trajectories * (tm.inner_steps + 1)

  def mean_loss(p, batch):
    values, metrics = jax.vmap(lambda b: loss(p, b))(batch)
    return values.mean(), metrics

  k_task, k_ep = jax.random.split(key)
  tasks = sample_tasks(k_task, weights, tm.meta_batch)
  batch = jax.vmap(lambda kk, t: sample(kk, t, per_task))(jax.random.split(k_ep, tm.meta_batch), tasks)
  params, state, metrics = optim.step(mean_loss, opt)(*carry, batch)
  return (params, state), metrics["success"].mean()


def meta_init(params, alpha, opt):
  """Meta-parameters {"params": θ, "lr": α per parameter array} and their `opt` state; α may be traced."""
  meta = {"params": params, "lr": maml.inner_lr(params, alpha, per="leaf")}
  return meta, opt.init(meta)


def meta_train(tm: Settings, loss, sample, opt, weights, meta, state, key, iterations: int):
  """Algorithm 1 alone: `iterations` meta-updates continuing from (meta, state): (meta, state, curves)."""
  step = lambda carry, k: meta_step(tm, loss, sample, opt, weights, carry, k)  # noqa: E731
  (meta, state), curve = jax.lax.scan(step, (meta, state), jax.random.split(key, iterations))
  return meta, state, curve


def train(tm: Settings, loss, sample, opt, weights, meta, plain, meta_keys, plain_keys):
  """Algorithm 1 and the plain agent side by side, one update each per (meta_keys, plain_keys) (n,) pair:
  meta and plain are (parameters, opt_state) -> (meta, plain, {"inner_success", "outer_success",
  "plain_success"} (n,))."""

  def step(carry, keys):
    meta, plain = carry
    meta, curve = meta_step(tm, loss, sample, opt, weights, meta, keys[0])
    plain, curve[CURVES[2]] = plain_step(tm, loss, sample, opt, weights, plain, keys[1])
    return (meta, plain), curve

  (meta, plain), curves = jax.lax.scan(step, (meta, plain), (meta_keys, plain_keys))
  return meta, plain, curves


# --- Algorithm 2: adaptation to a new task, and the test of every method


def adapt_and_score(tm: Settings, loss, sample, score, key, params, lr, task, validation=None) -> dict:
  """Algorithm 2 on one task: `adapt_updates` SGD steps (α = lr) of K fresh episodes each; the policy scored on
  the same evaluation episodes before the first step and after every `score_every`: {field: (P,)}, P = U / every
  + 1 points. With a `validation` score (its own episodes of the task), also {"validation_<field>": (P,)}: where
  that stops improving is where Algorithm 2 stops (final)."""
  k_adapt, k_eval = jax.random.split(key)
  updates, every = tm.adapt_updates, tm.score_every
  points = updates // every + 1
  # the last point's keys are never used (no steps after the last score)
  keys = jnp.concatenate([jax.random.split(k_adapt, updates), jnp.broadcast_to(k_adapt, (every,))])

  def scores(p):
    now = score(p, k_eval, task)
    if validation is not None:  # its own episodes (other houses, other keys); the fields it scores, no more
      kept = validation(p, jax.random.fold_in(k_eval, 1), task)
      now = {**now, **{f"validation_{f}": kept[f] for f in ("success", "spl") if f in kept}}
    return now

  def step(p, k):
    return maml.sgd_step(loss, p, lr, sample(k, task, tm.trajectories))[0]

  def steps(p, ks):  # one step as it always was; several, a scan
    return step(p, ks[0]) if every == 1 else jax.lax.scan(lambda p, k: (step(p, k), None), p, ks)[0]

  def point(p, xs):
    i, ks = xs
    now = scores(p)
    # One scan of P scores, the last without steps after it, traces `score` once, not twice. i is the scan's
    # counter, never batched, so under a vmap this stays a branch.
    return jax.lax.cond(i < points - 1, steps, lambda p, ks: p, p, ks), now

  return jax.lax.scan(point, params, (jnp.arange(points), keys.reshape((points, every) + keys.shape[1:])))[1]


def stop_point(curve: dict) -> np.ndarray:
  """(...) int: the point where Algorithm 2 stopped, from its curves {field: (..., P)}: the last, or, where a
  validation score was kept, the first with the best validation success (early stopping on validation)."""
  if "validation_success" not in curve:
    points = np.shape(curve["success"])  # (..., P): every score has a success
    return np.full(points[:-1], points[-1] - 1)
  return np.argmax(np.asarray(curve["validation_success"], float), -1)


def final(curve: dict, field: str) -> np.ndarray:
  """(...) or (..., E): a field after Algorithm 2 from its curves {field: (..., P) or (..., P, E)}: at its
  stop_point."""
  values, stop = np.asarray(curve[field]), stop_point(curve)
  at = stop.reshape(stop.shape + (1,) * (values.ndim - stop.ndim))
  return np.take_along_axis(values, at, stop.ndim).squeeze(stop.ndim)


def adapt_tasks(adapt, params, lr, tasks, key) -> dict:
  """Algorithm 2 from one start on each of (n, 2) tasks, keys split from `key`: {field: (n, P)}."""
  keys = jax.random.split(key, tasks.shape[0])
  return jax.vmap(adapt, (0, None, None, 0))(keys, params, lr, tasks)


def evaluate(tm: Settings, adapt, starts, sets: dict, hosts, key_tasks, key_adapt) -> dict:
  """Every method from its start (`method_starts`) on each scenario's test tasks, the same tasks and episodes for
  every method; adapt(key, params, lr, task) is Algorithm 2: {scenario: {method: {field: (tasks, P)}},
  "tasks": (tasks, 2)}."""
  tasks = test_tasks(key_tasks, hosts, sets, tm.eval_tasks)
  scores = jax.vmap(lambda p, lr: adapt_tasks(adapt, p, lr, tasks, key_adapt))(*starts)  # (methods, S · tasks, ..)
  return by_scenario(scores, tasks, tuple(sets), tm.eval_tasks)


def validation_curves(tm: Settings, adapt, params, lrs, weights, key) -> jax.Array:
  """(A, P) Algorithm 2's mean success curve from `params` with each α of `lrs` (A,), on new tasks drawn from
  `weights` (validate's, the same tasks and episodes for every α): where α is chosen on validation."""
  k_tasks, k_adapt = jax.random.split(key)
  tasks = sample_tasks(k_tasks, weights, tm.eval_tasks)
  per_lr = lambda a: adapt_tasks(adapt, params, maml.inner_lr(params, a, per="leaf"), tasks, k_adapt)  # noqa: E731
  return jax.vmap(lambda a: per_lr(a)["success"].mean(0))(lrs)


def validate(tm: Settings, adapt, meta, weights, key):
  """text-MAML §IV's grid criterion: success after adapting meta to new tasks drawn from `weights`."""
  k_tasks, k_adapt = jax.random.split(key)
  tasks = sample_tasks(k_tasks, weights, tm.eval_tasks)
  return adapt_tasks(adapt, meta["params"], meta["lr"], tasks, k_adapt)["success"][:, -1].mean()


# --- The summary, its verdicts and the table


def summarise(results: dict, scenarios: tuple, fields: tuple, claim_fields: tuple) -> dict:
  """summary[method][scenario]: each field after adaptation (mean over seeds × tasks, ± 95 % over seeds, or over
  tasks for one seed), after one update, and its curve; summary["claims"]: MAML's paired difference to each rival
  in each of `claim_fields` (higher is better), its interval and verdict."""
  summary = {m: {} for m in METHODS}
  for scenario in scenarios:
    for method in METHODS:
      curve = results[scenario][method]
      r = {f: np.asarray(curve[f], float) for f in fields}  # (S, tasks, P)
      row = {}
      for f in fields:
        row[f], row[f"{f}_ci"] = mean_ci(final(curve, f))
        row[f"{f}_after_one_update"] = float(r[f][..., min(1, r[f].shape[-1] - 1)].mean())
        row[f"{f}_curve"] = [float(x) for x in r[f].mean((0, 1))]
      row["seeds"] = int(r[fields[0]].shape[0])
      if "validation_success" in curve:  # where Algorithm 2 stopped: the mean point index (0: before any update)
        row["stop_point"] = float(stop_point(curve).mean())
      summary[method][scenario] = row
  summary["adaptation"] = [
    {"claim": f"{method}: after > before", **adaptation_effect(results, method, scenarios, claim_fields)}
    for method in ADAPTERS
  ]
  claims = []
  for other in RIVALS:
    row = {"claim": f"maml > {other}", "reported": REPORTED[other]}
    for scenario in scenarios:
      row[scenario] = {}
      for f in claim_fields:
        a, b = final(results[scenario]["maml"], f), final(results[scenario][other], f)
        mean, half = paired(a, b)
        same = np.array_equal(a, b)
        row[scenario][f] = {"diff": mean, "ci": half, "verdict": verdict(mean, half, a.shape[0], same)}
    claims.append(row)
  summary["claims"] = claims
  return summary


def adaptation_effect(results: dict, method: str, scenarios: tuple, fields: tuple) -> dict:
  """{scenario: {field: {diff, ci, verdict}}}: the method's score after Algorithm 2 (final) minus before its first
  update, on the same evaluation episodes from the same start, each seed's mean over its tasks, a Student t over the
  seeds (over tasks for one seed); "underpowered" where the half-width is over GOAL and holds 0."""
  out = {}
  for scenario in scenarios:
    out[scenario] = {}
    for f in fields:
      curve = results[scenario][method]
      before, after = np.asarray(curve[f], float)[..., 0], final(curve, f)  # (S, tasks)
      mean, half = paired(after, before)
      same = np.array_equal(after, before)
      out[scenario][f] = {"diff": mean, "ci": half, "verdict": verdict(mean, half, after.shape[0], same, GOAL)}
  return out
