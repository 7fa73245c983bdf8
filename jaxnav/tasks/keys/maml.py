"""text-MAML's procedure on the keys task: meta-train (Algorithm 1), meta-adapt to new tasks (Algorithm 2).

A task is (placement model, target class): its episodes are houses of that model, objects placed afresh, that
target. Meta-training samples tasks from the training models × trained targets; the three scenarios then adapt to
an untrained target in seen houses (`unseen_target`), a trained target under a new placement model in new houses
(`unseen_model`), or both (`both_unseen`), against the plain REINFORCE agent without adaptation (`no_adapt`), the
same agent fine-tuned with the same budget (`finetune`) and a blank model trained on the task alone (`scratch`).
Every adaptation is Algorithm 2: `adapt_updates` policy-gradient SGD steps of K fresh episodes each.
The whole study of one seed is a pure function, so seeds are one more `jax.vmap`; `begin`, `advance` and
`finish` are the same study in resumable chunks of meta-updates.
"""

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim, semantics
from jaxnav.algos import maml, text_maml
from jaxnav.algos.text_maml import METHODS
from jaxnav.layout import categorical, place_objects, sample_layout
from jaxnav.spec import SceneSpec
from jaxnav.splits import held_out
from jaxnav.tasks.keys import env, policy
from jaxnav.tasks.keys import loss as loss_lib
from jaxnav.tasks.keys.config import MamlConfig, validate_maml

SCENARIOS = ("unseen_target", "unseen_model", "both_unseen")


def model_rules(spec: SceneSpec, cfg: MamlConfig) -> jnp.ndarray:
  """(M, T, F): the training models, then the unseen ones."""
  s = cfg.splits
  return jnp.asarray(
    text_maml.model_stack(
      spec, s.model_seed, cfg.maml.train_models, cfg.maml.unseen_model_seed, cfg.maml.unseen_models, s.model_support
    )
  )


def target_vectors(spec: SceneSpec, cfg: MamlConfig) -> jnp.ndarray:
  """(T, D) target encodings: word vectors, or one-hot codes in the same space (no relation to any landmark)."""
  furniture_vec, target_vec = semantics.class_vectors(spec)
  if cfg.target_encoding == "onehot":
    return jnp.eye(spec.num_targets, furniture_vec.shape[1])
  return jnp.asarray(target_vec)


class StudyState(NamedTuple):
  """One seed's study between chunks of (meta-)training: what a resumable checkpoint holds."""

  params: dict  # {"maml": meta {"params", "lr"}, "plain": the plain agent's parameters}
  opt_state: dict  # {"maml": Adam state of meta, "plain": Adam state of the plain agent}
  houses: object  # (M, H, ...) Layout
  can_host: jax.Array  # (M, H, T) bool
  target_vec: jax.Array  # (T, D) the target encoding (an array, so both encodings share one program)
  rngs: dict  # PRNG keys: {"init", "tasks", "adapt"} of the evaluation, {"meta", "plain"} (N,) per update
  update: jax.Array  # () int32, outer updates done


class Study(NamedTuple):
  """The study of one seed (`run` = begin, advance N, finish) and its parts, for benchmarks and notebooks."""

  run: Callable  # run(key, target_vectors=cfg's) -> results (see make_study)
  begin: Callable  # (key, target_vectors) -> StudyState before the first update
  advance: Callable  # (state, n) -> (state, {"inner_success", "outer_success", "plain_success"} (n,))
  finish: Callable  # (state) -> results without the training curves
  sample_houses: Callable  # (key) -> (houses (M, H), can_host (M, H, T))
  make_sampler: Callable  # (houses, can_host) -> sample(key, task (2,), n) -> loss batch of n episodes
  task_weights: Callable  # (can_host, models (M,) bool, targets (T,) bool) -> (M, T) weights
  sample_tasks: Callable  # (key, weights, n) -> (n, 2) tasks
  loss: Callable  # (params, batch) -> (REINFORCE loss, {"success", "steps"}), cfg's target encoding
  meta_init: Callable  # (params, alpha) -> (meta, opt_state)
  meta_train: Callable  # (key, loss, sample, weights, meta, state, beta, iterations) -> (meta, state, curve)
  init: Callable  # (key) -> fresh GCN parameters
  seen_model: jax.Array  # (M,) bool: the meta-training models
  unseen_target: jax.Array  # (T,) bool: the held-out targets


def make_study(cfg: MamlConfig, spec: SceneSpec) -> Study:
  """Study.run(key) -> results of one seed (vmap it over keys for several):

  {"meta_curve": {"inner_success", "outer_success"} (N,), "baseline_curve": (N,), "params": {...},
   scenario: {method: {"success" (tasks,), "steps" (tasks,), "curve" (tasks, U + 1)}, "tasks": (tasks, 2)}}
  """
  validate_maml(cfg, spec)
  tm = cfg.maml  # text-MAML's settings
  furniture_vec = jnp.asarray(semantics.class_vectors(spec)[0])
  default_targets = target_vectors(spec, cfg)
  rules = model_rules(spec, cfg)  # (M, T, F)
  n_models = rules.shape[0]
  unseen_target = jnp.asarray(held_out(spec, cfg.splits.held_out_targets, 1))  # (T,)
  seen_model = jnp.arange(n_models) < tm.train_models  # (M,)
  opt = optim.adam(tm.outer_lr)
  n_embed = furniture_vec.shape[1]

  def sample_houses(key):
    """Stacked (M, H) houses and can_host (M, H, T): whether a house has furniture a target may lie beside."""
    houses = jax.vmap(
      lambda k, r: jax.vmap(lambda kk: sample_layout(kk, spec, r, geodesic=False))(
        jax.random.split(k, cfg.splits.houses)
      )
    )(jax.random.split(key, n_models), rules)
    weights = rules[jnp.arange(n_models)[:, None, None], :, jnp.maximum(houses.furn_class, 0)]  # (M, H, S, T)
    can_host = jnp.any((weights > 0) & (houses.furn_class >= 0)[..., None], axis=2)
    return houses, can_host

  task_weights, sample_tasks = text_maml.task_weights, text_maml.sample_tasks

  def make_sampler(houses, can_host):
    def sample(key, task, n: int):
      """A batch of n episodes of task (model, target) — houses of that model that can host the target, objects
      placed afresh — and the (n,) keys of their picks: what the policy-gradient loss takes."""
      m, t = task[0], task[1]
      k_house, k_objects, k_picks = jax.random.split(key, 3)
      h = jax.vmap(lambda k: categorical(k, can_host[m, :, t].astype(jnp.float32)))(jax.random.split(k_house, n))
      house = jax.tree_util.tree_map(lambda x: x[m, h], houses)
      first = jnp.arange(spec.num_targets) == t
      layouts = jax.vmap(lambda k, hs: place_objects(k, spec, hs, rules[m], first))(
        jax.random.split(k_objects, n), house
      )
      return jax.vmap(lambda lay: env.make_task(lay, 0, rules[m]))(layouts), jax.random.split(k_picks, n)

    return sample

  def make_loss(target_vec):
    return lambda params, batch: reinforce_loss(params, batch, target_vec)

  def reinforce_loss(params, batch, target_vec):
    """REINFORCE on a batch of episodes (γ = 0: each pick's reward is its credit) with the batch's per-pick mean
    reward as baseline and the first pick's entropy bonus; picks are sampled here, from `params`."""
    episodes, pick_keys = batch
    logits = jax.vmap(lambda e: policy.logits(params, e, furniture_vec, target_vec))(episodes)
    played = jax.vmap(loss_lib.play)(pick_keys, logits, episodes)
    baseline = loss_lib.batch_baseline(played)
    values = jax.vmap(lambda lg, e, p: loss_lib.surrogate(lg, e, p, baseline, gamma=0.0, entropy=cfg.entropy))(
      logits, episodes, played
    )
    return values.mean(), {"success": played.success.mean(), "steps": played.steps.mean()}

  def make_meta_step(loss, sample, weights, beta):
    """One outer Adam(β) update of meta = {"params", "lr"} on a meta-batch of tasks adapted with `inner_steps`
    SGD steps: ((meta, state), key) -> ((meta, state), {"inner_success", "outer_success"})."""
    update = maml.make_meta_update(loss, optim.adam(beta), first_order=tm.first_order, learn_lr=tm.learn_inner_lr)

    def step(carry, k):
      meta, state = carry
      k_task, k_inner, k_outer = jax.random.split(k, 3)
      tasks = sample_tasks(k_task, weights, tm.meta_batch)
      inner = jax.vmap(
        lambda kk, t: jax.vmap(lambda k3: sample(k3, t, tm.trajectories))(jax.random.split(kk, tm.inner_steps))
      )(jax.random.split(k_inner, tm.meta_batch), tasks)
      outer = jax.vmap(lambda kk, t: sample(kk, t, tm.trajectories))(jax.random.split(k_outer, tm.meta_batch), tasks)
      meta, state, metrics = update(meta, state, inner, outer)
      return (meta, state), {
        "inner_success": metrics["inner"]["success"][:, 0].mean(),
        "outer_success": metrics["outer"]["success"].mean(),
      }

    return step

  def meta_train(key, loss, sample, weights, meta, state, beta, iterations: int):
    """Algorithm 1: `iterations` meta-updates continuing from (meta, state); α and β may be traced (a vmapped
    grid)."""
    step = make_meta_step(loss, sample, weights, beta)
    (meta, state), curve = jax.lax.scan(step, (meta, state), jax.random.split(key, iterations))
    return meta, state, curve

  def meta_init(params, alpha):
    """Meta-parameters {"params": θ, "lr": α per parameter array} and their Adam state."""
    meta = {"params": params, "lr": maml.inner_lr(params, alpha, per="leaf")}
    return meta, opt.init(meta)  # Adam's state does not depend on its learning rate

  def plain_step(loss, sample, weights, params, state, key):
    """One Adam update of the keys study's REINFORCE agent on the same tasks and as many episodes as a
    meta-update consumes."""
    per_task = tm.trajectories * (tm.inner_steps + 1)

    def mean_loss(p, batch):
      values, metrics = jax.vmap(lambda b: loss(p, b))(batch)
      return values.mean(), metrics

    k_task, k_ep = jax.random.split(key)
    tasks = sample_tasks(k_task, weights, tm.meta_batch)
    batch = jax.vmap(lambda kk, t: sample(kk, t, per_task))(jax.random.split(k_ep, tm.meta_batch), tasks)
    params, state, metrics = optim.step(mean_loss, opt)(params, state, batch)
    return params, state, metrics["success"].mean()

  def adapt_and_evaluate(key, loss, sample, params, lr, task):
    """Algorithm 2 on one task: the success curve over `adapt_updates` SGD steps, then success and steps of the
    adapted policy on `eval_episodes` fresh episodes."""
    k_adapt, k_eval = jax.random.split(key)
    batches = jax.vmap(lambda k: sample(k, task, tm.trajectories))(jax.random.split(k_adapt, tm.adapt_updates))
    adapted, metrics = maml.adapt(loss, params, lr, batches)
    _, final = loss(adapted, sample(k_eval, task, tm.task_episodes))
    curve = jnp.concatenate([metrics["success"], final["success"][None]])
    return final["success"], final["steps"], curve

  def begin(key, target_vec=default_targets) -> StudyState:
    k_houses, k_init, k_meta, k_plain, k_tasks, k_adapt = jax.random.split(key, 6)
    houses, can_host = sample_houses(k_houses)
    init = policy.init(k_init, n_embed)
    meta, meta_state = meta_init(init, tm.inner_lr)
    return StudyState(
      {"maml": meta, "plain": init},
      {"maml": meta_state, "plain": opt.init(init)},
      houses,
      can_host,
      target_vec,
      {
        "init": k_init,
        "tasks": k_tasks,
        "adapt": k_adapt,
        "meta": jax.random.split(k_meta, tm.iterations),
        "plain": jax.random.split(k_plain, tm.iterations),
      },
      jnp.zeros((), jnp.int32),
    )

  def advance(st: StudyState, n: int):
    """The next n meta-updates (Algorithm 1) and n updates of the plain agent (n static, at most N − done)."""
    loss, sample = make_loss(st.target_vec), make_sampler(st.houses, st.can_host)
    weights = task_weights(st.can_host, seen_model, ~unseen_target)
    meta_step = make_meta_step(loss, sample, weights, tm.outer_lr)

    def step(carry, u):
      (meta, meta_state), (plain, plain_state) = carry
      (meta, meta_state), curve = meta_step((meta, meta_state), st.rngs["meta"][u])
      plain, plain_state, curve["plain_success"] = plain_step(
        loss, sample, weights, plain, plain_state, st.rngs["plain"][u]
      )
      return ((meta, meta_state), (plain, plain_state)), curve

    carry = ((st.params["maml"], st.opt_state["maml"]), (st.params["plain"], st.opt_state["plain"]))
    ((meta, meta_state), (plain, plain_state)), curves = jax.lax.scan(step, carry, st.update + jnp.arange(n))
    return st._replace(
      params={"maml": meta, "plain": plain}, opt_state={"maml": meta_state, "plain": plain_state}, update=st.update + n
    ), curves

  def finish(st: StudyState) -> dict:
    """Algorithm 2 for every method on the three scenarios' test tasks (the same episodes for every method)."""
    loss, sample = make_loss(st.target_vec), make_sampler(st.houses, st.can_host)
    meta, plain = st.params["maml"], st.params["plain"]
    # Every method is Algorithm 2 from its own start (no_adapt: α = 0), stacked so one vmap runs them all.
    scratch = policy.init(jax.random.fold_in(st.rngs["init"], 1), n_embed)
    stacked = text_maml.method_starts(plain, meta, scratch, tm.inner_lr)
    sets = text_maml.scenarios(SCENARIOS, seen_model, unseen_target)
    tasks = text_maml.test_tasks(st.rngs["tasks"], st.can_host, sets, tm.eval_tasks)  # (scenarios · tasks, 2)
    ks = jax.random.split(st.rngs["adapt"], tasks.shape[0])  # the same episodes for every method
    per_task = jax.vmap(lambda k, t, p, lr: adapt_and_evaluate(k, loss, sample, p, lr, t), (0, 0, None, None))
    success, steps, curve = jax.vmap(lambda start: per_task(ks, tasks, *start))(stacked)  # (methods, S · tasks, ...)
    results = {"success": success, "steps": steps, "curve": curve}
    out = text_maml.by_scenario(results, tasks, SCENARIOS, tm.eval_tasks)
    out["params"] = {"maml": meta["params"], "maml_inner_lr": meta["lr"], "no_adapt": plain}
    return out

  def study(key, target_vec=default_targets):
    """One seed, start to end; `target_vec` (T, D) an argument so that both encodings share one program."""
    st, curves = advance(begin(key, target_vec), tm.iterations)
    return {**finish(st), "baseline_curve": curves.pop("plain_success"), "meta_curve": curves}

  return Study(
    study,
    begin,
    advance,
    finish,
    sample_houses,
    make_sampler,
    task_weights,
    sample_tasks,
    make_loss(default_targets),
    meta_init,
    meta_train,
    lambda key: policy.init(key, n_embed),
    seen_model,
    unseen_target,
  )


def summarise(results, cfg: MamlConfig) -> dict:
  """summary.json's body: per scenario and method, success@10 and steps (10 for a miss) after adaptation over
  seeds × tasks, with the std over seeds of each seed's mean; success after one adaptation update; and MAML's
  paired gap to each other method (same tasks and episodes in every seed): mean and standard error over seeds."""
  summary = {}
  for scenario in SCENARIOS:
    r = results[scenario]
    per_seed = {m: np.asarray(r[m]["success"], float).mean(1) for m in METHODS}  # (seeds,)
    for method in METHODS:
      success, steps = np.asarray(r[method]["success"], float), np.asarray(r[method]["steps"], float)
      after_one = np.asarray(r[method]["curve"], float)[..., min(1, cfg.maml.adapt_updates)]
      summary.setdefault(scenario, {})[method] = {
        "success_mean": float(success.mean()),
        "success_std": float(per_seed[method].std()),
        "steps_mean": float(steps.mean()),
        "steps_std": float(steps.mean(1).std()),
        "success_after_one_update": float(after_one.mean()),
        "seeds": int(success.shape[0]),
      }
    summary[scenario]["maml_gap"] = {}
    for other in ("no_adapt", "finetune", "scratch"):
      gap = per_seed["maml"] - per_seed[other]
      summary[scenario]["maml_gap"][other] = {
        "mean": float(gap.mean()),
        "sem": float(gap.std(ddof=1) / np.sqrt(gap.size)) if gap.size > 1 else None,
      }
  return summary


def table(summary: dict, cfg: MamlConfig) -> str:
  """Markdown: success@10 (± std over seeds), mean steps and success after one update per scenario and method,
  with whether MAML's paired gap to fine-tuning and to no adaptation exceeds twice its standard error."""
  lines = ["| scenario | " + " | ".join(METHODS) + " |", "|---" * (len(METHODS) + 1) + "|"]
  for scenario in SCENARIOS:
    cells = [
      f"{r['success_mean']:.3f} ± {r['success_std']:.3f} ({r['steps_mean']:.2f} steps; "
      f"{r['success_after_one_update']:.2f} after 1 update)"
      for r in (summary[scenario][m] for m in METHODS)
    ]
    lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
  seeds = summary[SCENARIOS[0]]["maml"]["seeds"]
  lines += [
    "",
    f"success@10 after {cfg.maml.adapt_updates} adaptation updates of {cfg.maml.trajectories} episodes "
    f"(no_adapt: none), {cfg.maml.eval_tasks} test tasks per scenario × {seeds} seeds, {cfg.maml.task_episodes} "
    "episodes each; ± is the std of the seeds' means; steps count 10 for a miss; 'after 1 update' is the "
    "success of the episodes of the second adaptation update.",
    "",
  ]
  for scenario in SCENARIOS:
    for other in ("finetune", "no_adapt"):
      g = summary[scenario]["maml_gap"][other]
      if g["sem"] is None:
        lines.append(f"- {scenario}: MAML − {other} = {g['mean']:+.3f} (one seed: no verdict)")
        continue
      verdict = (
        "beats" if g["mean"] > 2 * g["sem"] else "loses to" if g["mean"] < -2 * g["sem"] else "is within noise of"
      )
      lines.append(
        f"- {scenario}: MAML {verdict} {other} after adaptation ({g['mean']:+.3f} ± {g['sem']:.3f}, "
        "paired over seeds)"
      )
  return "\n".join(lines) + "\n"


def ablation_table(by_encoding: dict) -> str:
  """Markdown: text-MAML's target-encoding ablation, success@10 per scenario for word vectors vs one-hot targets."""
  encodings = list(by_encoding)
  lines = [
    "| scenario | method | " + " | ".join(f"{e} targets" for e in encodings) + " |",
    "|---|---|" + "---|" * len(encodings),
  ]
  for scenario in SCENARIOS:
    for method in ("no_adapt", "maml"):
      cells = [
        f"{s[scenario][method]['success_mean']:.3f} ± {s[scenario][method]['success_std']:.3f}"
        for s in by_encoding.values()
      ]
      lines.append(f"| {scenario} | {method} | " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"
