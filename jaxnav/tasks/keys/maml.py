"""text-MAML's procedure on the keys task: meta-train (Algorithm 1), meta-adapt to new tasks (Algorithm 2).

A task is (placement model, target class): its episodes are houses of that model, objects placed afresh, that
target. Meta-training samples tasks from the training models × trained targets; the three scenarios then adapt to
an untrained target in seen houses (`unseen_target`), a trained target under a new placement model in new houses
(`unseen_model`), or both (`both_unseen`), against the plain REINFORCE agent without adaptation (`no_adapt`), the
same agent fine-tuned with the same budget (`finetune`) and a blank model trained on the task alone (`scratch`).
Every adaptation is Algorithm 2: `adapt_updates` policy-gradient SGD steps of K fresh episodes each.
The whole study of one seed is a pure function, `run(cfg, spec, key)`, so seeds are one more `jax.vmap` (bind the
configuration with functools.partial); `begin`, `advance` and `finish` are the same study in resumable chunks of
meta-updates.
"""

from functools import partial
from typing import NamedTuple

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
  s, tm = cfg.splits, cfg.maml
  return jnp.asarray(
    text_maml.model_stack(spec, s.model_seed, tm.train_models, tm.unseen_model_seed, tm.unseen_models, s.model_support)
  )


def seen_models(cfg: MamlConfig) -> jax.Array:
  """(M,) bool: the meta-training models."""
  return jnp.arange(cfg.maml.train_models + cfg.maml.unseen_models) < cfg.maml.train_models


def unseen_targets(spec: SceneSpec, cfg: MamlConfig) -> jax.Array:
  """(T,) bool: the held-out targets."""
  return jnp.asarray(held_out(spec, cfg.splits.held_out_targets, 1))


def target_vectors(spec: SceneSpec, cfg: MamlConfig) -> jnp.ndarray:
  """(T, D) target encodings: word vectors, or one-hot codes in the same space (no relation to any landmark)."""
  furniture_vec, target_vec = semantics.class_vectors(spec)
  if cfg.target_encoding == "onehot":
    return jnp.eye(spec.num_targets, furniture_vec.shape[1])
  return jnp.asarray(target_vec)


def init(spec: SceneSpec, key) -> dict:
  """Fresh GCN parameters."""
  return policy.init(key, semantics.class_vectors(spec)[0].shape[1])


class StudyState(NamedTuple):
  """One seed's study between chunks of (meta-)training: what a resumable checkpoint holds."""

  params: dict  # {"maml": meta {"params", "lr"}, "plain": the plain agent's parameters}
  opt_state: dict  # {"maml": Adam state of meta, "plain": Adam state of the plain agent}
  houses: object  # (M, H, ...) Layout
  can_host: jax.Array  # (M, H, T) bool
  target_vec: jax.Array  # (T, D) the target encoding (an array, so both encodings share one program)
  rngs: dict  # PRNG keys: {"init", "tasks", "adapt"} of the evaluation, {"meta", "plain"} (N,) per update
  update: jax.Array  # () int32, outer updates done


def sample_houses(cfg: MamlConfig, spec: SceneSpec, key):
  """Stacked (M, H) houses and can_host (M, H, T): whether a house has furniture a target may lie beside."""
  rules = model_rules(spec, cfg)
  n_models = rules.shape[0]
  houses = jax.vmap(
    lambda k, r: jax.vmap(lambda kk: sample_layout(kk, spec, r, geodesic=False))(jax.random.split(k, cfg.splits.houses))
  )(jax.random.split(key, n_models), rules)
  weights = rules[jnp.arange(n_models)[:, None, None], :, jnp.maximum(houses.furn_class, 0)]  # (M, H, S, T)
  can_host = jnp.any((weights > 0) & (houses.furn_class >= 0)[..., None], axis=2)
  return houses, can_host


def sample_episodes(cfg: MamlConfig, spec: SceneSpec, houses, can_host, key, task, n: int):
  """A batch of n episodes of task (model, target) — houses of that model that can host the target, objects placed
  afresh — and the (n,) keys of their picks: what the policy-gradient loss takes."""
  rules = model_rules(spec, cfg)
  m, t = task[0], task[1]
  k_house, k_objects, k_picks = jax.random.split(key, 3)
  h = jax.vmap(lambda k: categorical(k, can_host[m, :, t].astype(jnp.float32)))(jax.random.split(k_house, n))
  house = jax.tree_util.tree_map(lambda x: x[m, h], houses)
  first = jnp.arange(spec.num_targets) == t
  layouts = jax.vmap(lambda k, hs: place_objects(k, spec, hs, rules[m], first))(jax.random.split(k_objects, n), house)
  return jax.vmap(lambda lay: env.make_task(lay, 0, rules[m]))(layouts), jax.random.split(k_picks, n)


def reinforce_loss(cfg: MamlConfig, spec: SceneSpec, target_vec, params, batch):
  """REINFORCE on a batch of episodes (γ = 0: each pick's reward is its credit) with the batch's per-pick mean
  reward as baseline and the first pick's entropy bonus; picks are sampled here, from `params`."""
  furniture_vec = jnp.asarray(semantics.class_vectors(spec)[0])
  episodes, pick_keys = batch
  logits = jax.vmap(lambda e: policy.logits(params, e, furniture_vec, target_vec))(episodes)
  played = jax.vmap(loss_lib.play)(pick_keys, logits, episodes)
  baseline = loss_lib.batch_baseline(played)
  values = jax.vmap(lambda lg, e, p: loss_lib.surrogate(lg, e, p, baseline, gamma=0.0, entropy=cfg.entropy))(
    logits, episodes, played
  )
  return values.mean(), {"success": played.success.mean(), "steps": played.steps.mean()}


def meta_step(cfg: MamlConfig, loss, sample, weights, beta, carry, key):
  """One outer Adam(β) update of meta = {"params", "lr"} on a meta-batch of tasks adapted with `inner_steps` SGD
  steps: ((meta, state), key) -> ((meta, state), {"inner_success", "outer_success"}); `sample(key, task, n)` draws
  a loss batch."""
  tm = cfg.maml
  update = maml.make_meta_update(loss, optim.adam(beta), first_order=tm.first_order, learn_lr=tm.learn_inner_lr)
  meta, state = carry
  k_task, k_inner, k_outer = jax.random.split(key, 3)
  tasks = text_maml.sample_tasks(k_task, weights, tm.meta_batch)
  inner = jax.vmap(
    lambda kk, t: jax.vmap(lambda k3: sample(k3, t, tm.trajectories))(jax.random.split(kk, tm.inner_steps))
  )(jax.random.split(k_inner, tm.meta_batch), tasks)
  outer = jax.vmap(lambda kk, t: sample(kk, t, tm.trajectories))(jax.random.split(k_outer, tm.meta_batch), tasks)
  meta, state, metrics = update(meta, state, inner, outer)
  return (meta, state), {
    "inner_success": metrics["inner"]["success"][:, 0].mean(),
    "outer_success": metrics["outer"]["success"].mean(),
  }


def meta_train(cfg: MamlConfig, key, loss, sample, weights, meta, state, beta, iterations: int):
  """Algorithm 1: `iterations` meta-updates continuing from (meta, state); α and β may be traced (a vmapped
  grid)."""
  step = partial(meta_step, cfg, loss, sample, weights, beta)
  (meta, state), curve = jax.lax.scan(step, (meta, state), jax.random.split(key, iterations))
  return meta, state, curve


def meta_init(cfg: MamlConfig, params, alpha):
  """Meta-parameters {"params": θ, "lr": α per parameter array} and their Adam state."""
  meta = {"params": params, "lr": maml.inner_lr(params, alpha, per="leaf")}
  return meta, optim.adam(cfg.maml.outer_lr).init(meta)  # Adam's state does not depend on its learning rate


def plain_step(cfg: MamlConfig, loss, sample, weights, params, state, key):
  """One Adam update of the keys study's REINFORCE agent on the same tasks and as many episodes as a meta-update
  consumes."""
  tm = cfg.maml
  per_task = tm.trajectories * (tm.inner_steps + 1)

  def mean_loss(p, batch):
    values, metrics = jax.vmap(lambda b: loss(p, b))(batch)
    return values.mean(), metrics

  k_task, k_ep = jax.random.split(key)
  tasks = text_maml.sample_tasks(k_task, weights, tm.meta_batch)
  batch = jax.vmap(lambda kk, t: sample(kk, t, per_task))(jax.random.split(k_ep, tm.meta_batch), tasks)
  params, state, metrics = optim.step(mean_loss, optim.adam(tm.outer_lr))(params, state, batch)
  return params, state, metrics["success"].mean()


def adapt_and_evaluate(cfg: MamlConfig, key, loss, sample, params, lr, task):
  """Algorithm 2 on one task: the success curve over `adapt_updates` SGD steps, then success and steps of the
  adapted policy on `task_episodes` fresh episodes."""
  tm = cfg.maml
  k_adapt, k_eval = jax.random.split(key)
  batches = jax.vmap(lambda k: sample(k, task, tm.trajectories))(jax.random.split(k_adapt, tm.adapt_updates))
  adapted, metrics = maml.adapt(loss, params, lr, batches)
  _, final = loss(adapted, sample(k_eval, task, tm.task_episodes))
  curve = jnp.concatenate([metrics["success"], final["success"][None]])
  return final["success"], final["steps"], curve


def begin(cfg: MamlConfig, spec: SceneSpec, key, target_vec=None) -> StudyState:
  """One seed's study before its first update; `target_vec` (T, D) defaults to cfg's encoding. SpecError names an
  impossible setting."""
  validate_maml(cfg, spec)
  target_vec = target_vectors(spec, cfg) if target_vec is None else target_vec
  k_houses, k_init, k_meta, k_plain, k_tasks, k_adapt = jax.random.split(key, 6)
  houses, can_host = sample_houses(cfg, spec, k_houses)
  params = init(spec, k_init)
  meta, meta_state = meta_init(cfg, params, cfg.maml.inner_lr)
  return StudyState(
    {"maml": meta, "plain": params},
    {"maml": meta_state, "plain": optim.adam(cfg.maml.outer_lr).init(params)},
    houses,
    can_host,
    target_vec,
    {
      "init": k_init,
      "tasks": k_tasks,
      "adapt": k_adapt,
      "meta": jax.random.split(k_meta, cfg.maml.iterations),
      "plain": jax.random.split(k_plain, cfg.maml.iterations),
    },
    jnp.zeros((), jnp.int32),
  )


def advance(cfg: MamlConfig, spec: SceneSpec, st: StudyState, n: int):
  """The next n meta-updates (Algorithm 1) and n updates of the plain agent (n static, at most N − done):
  (state, {"inner_success", "outer_success", "plain_success"} (n,))."""
  loss = partial(reinforce_loss, cfg, spec, st.target_vec)
  sample = partial(sample_episodes, cfg, spec, st.houses, st.can_host)
  weights = text_maml.task_weights(st.can_host, seen_models(cfg), ~unseen_targets(spec, cfg))

  def step(carry, u):
    (meta, meta_state), (plain, plain_state) = carry
    (meta, meta_state), curve = meta_step(
      cfg, loss, sample, weights, cfg.maml.outer_lr, (meta, meta_state), st.rngs["meta"][u]
    )
    plain, plain_state, curve["plain_success"] = plain_step(
      cfg, loss, sample, weights, plain, plain_state, st.rngs["plain"][u]
    )
    return ((meta, meta_state), (plain, plain_state)), curve

  carry = ((st.params["maml"], st.opt_state["maml"]), (st.params["plain"], st.opt_state["plain"]))
  ((meta, meta_state), (plain, plain_state)), curves = jax.lax.scan(step, carry, st.update + jnp.arange(n))
  return st._replace(
    params={"maml": meta, "plain": plain}, opt_state={"maml": meta_state, "plain": plain_state}, update=st.update + n
  ), curves


def finish(cfg: MamlConfig, spec: SceneSpec, st: StudyState) -> dict:
  """Algorithm 2 for every method on the three scenarios' test tasks (the same episodes for every method)."""
  loss = partial(reinforce_loss, cfg, spec, st.target_vec)
  sample = partial(sample_episodes, cfg, spec, st.houses, st.can_host)
  meta, plain = st.params["maml"], st.params["plain"]
  # Every method is Algorithm 2 from its own start (no_adapt: α = 0), stacked so one vmap runs them all.
  scratch = init(spec, jax.random.fold_in(st.rngs["init"], 1))
  stacked = text_maml.method_starts(plain, meta, scratch, cfg.maml.inner_lr)
  sets = text_maml.scenarios(SCENARIOS, seen_models(cfg), unseen_targets(spec, cfg))
  tasks = text_maml.test_tasks(st.rngs["tasks"], st.can_host, sets, cfg.maml.eval_tasks)  # (scenarios · tasks, 2)
  ks = jax.random.split(st.rngs["adapt"], tasks.shape[0])  # the same episodes for every method
  per_task = jax.vmap(lambda k, t, p, lr: adapt_and_evaluate(cfg, k, loss, sample, p, lr, t), (0, 0, None, None))
  success, steps, curve = jax.vmap(lambda start: per_task(ks, tasks, *start))(stacked)  # (methods, S · tasks, ...)
  out = text_maml.by_scenario(
    {"success": success, "steps": steps, "curve": curve}, tasks, SCENARIOS, cfg.maml.eval_tasks
  )
  out["params"] = {"maml": meta["params"], "maml_inner_lr": meta["lr"], "no_adapt": plain}
  return out


def run(cfg: MamlConfig, spec: SceneSpec, key, target_vec=None) -> dict:
  """One seed, start to end (begin, all N meta-updates, finish); vmap it over keys for several:

  {"meta_curve": {"inner_success", "outer_success"} (N,), "baseline_curve": (N,), "params": {...},
   scenario: {method: {"success" (tasks,), "steps" (tasks,), "curve" (tasks, U + 1)}, "tasks": (tasks, 2)}}
  """
  st, curves = advance(cfg, spec, begin(cfg, spec, key, target_vec), cfg.maml.iterations)
  return {**finish(cfg, spec, st), "baseline_curve": curves.pop("plain_success"), "meta_curve": curves}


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
