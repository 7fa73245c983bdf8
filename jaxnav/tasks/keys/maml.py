"""text-MAML's procedure on the keys task: meta-train (Algorithm 1), meta-adapt to new tasks (Algorithm 2).

A task is (placement model, target class): its episodes are houses of that model, objects placed afresh, that
target. Meta-training samples tasks from the training models × trained targets; the three scenarios then adapt to
an untrained target in seen houses (`unseen_target`), a trained target under a new placement model in new houses
(`unseen_model`), or both (`both_unseen`), against the plain REINFORCE agent without adaptation (`no_adapt`), the
same agent fine-tuned with the same budget (`finetune`) and a blank model trained on the task alone (`scratch`).
Every adaptation is Algorithm 2: `adapt_updates` policy-gradient SGD steps of K fresh episodes each. The study's
design, Algorithms 1 and 2, the summary and table are jaxnav.algos.text_maml's; this module supplies the keys
task's houses, episodes, loss and score. The whole study of one seed is a pure function, `run(cfg, spec, key)`, so
seeds are one more `jax.vmap` (bind the configuration with functools.partial); `begin`, `advance` and `finish` are
the same study in resumable chunks of meta-updates.
"""

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav import optim, semantics, tables
from jaxnav.algos import text_maml
from jaxnav.layout import categorical, place_objects, sample_layout
from jaxnav.spec import SceneSpec
from jaxnav.splits import held_out
from jaxnav.tasks.keys import env, policy
from jaxnav.tasks.keys import loss as loss_lib
from jaxnav.tasks.keys.checks import validate_maml
from jaxnav.tasks.keys.config import MamlConfig

SCENARIOS = ("unseen_target", "unseen_model", "both_unseen")


def model_rules(spec: SceneSpec, cfg: MamlConfig) -> jnp.ndarray:
  """(M, T, F): the training models, then the unseen ones."""
  s, tm = cfg.splits, cfg.maml
  return jnp.asarray(
    text_maml.model_stack(spec, s.model_seed, tm.train_models, tm.unseen_model_seed, tm.unseen_models, s.model_support)
  )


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


def score(cfg: MamlConfig, loss, sample, params, key, task) -> dict:
  """{"success", "steps"} of `params` on `task_episodes` episodes of the task (picks sampled, as in training)."""
  return loss(params, sample(key, task, cfg.maml.task_episodes))[1]


def begin(cfg: MamlConfig, spec: SceneSpec, key, target_vec=None) -> StudyState:
  """One seed's study before its first update; `target_vec` (T, D) defaults to cfg's encoding. SpecError names an
  impossible setting."""
  validate_maml(cfg, spec)
  target_vec = target_vectors(spec, cfg) if target_vec is None else target_vec
  k_houses, k_init, k_meta, k_plain, k_tasks, k_adapt = jax.random.split(key, 6)
  houses, can_host = sample_houses(cfg, spec, k_houses)
  params = init(spec, k_init)
  meta, meta_state = text_maml.meta_init(params, cfg.maml.inner_lr, optim.adam(cfg.maml.outer_lr))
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
  weights = text_maml.task_weights(st.can_host, text_maml.seen_models(cfg.maml), ~unseen_targets(spec, cfg))
  updates = st.update + jnp.arange(n)
  meta, plain, curves = text_maml.train(
    cfg.maml,
    loss,
    sample,
    optim.adam(cfg.maml.outer_lr),
    weights,
    (st.params["maml"], st.opt_state["maml"]),
    (st.params["plain"], st.opt_state["plain"]),
    st.rngs["meta"][updates],
    st.rngs["plain"][updates],
  )
  return st._replace(
    params={"maml": meta[0], "plain": plain[0]},
    opt_state={"maml": meta[1], "plain": plain[1]},
    update=st.update + n,
  ), curves


def finish(cfg: MamlConfig, spec: SceneSpec, st: StudyState) -> dict:
  """Algorithm 2 for every method on the three scenarios' test tasks (the same episodes for every method):
  {scenario: {method: {"success", "steps"} (tasks, P)}, "tasks"}, and the parameters."""
  loss = partial(reinforce_loss, cfg, spec, st.target_vec)
  sample = partial(sample_episodes, cfg, spec, st.houses, st.can_host)
  adapt = partial(text_maml.adapt_and_score, cfg.maml, loss, sample, partial(score, cfg, loss, sample))
  meta, plain = st.params["maml"], st.params["plain"]
  scratch = init(spec, jax.random.fold_in(st.rngs["init"], 1))
  starts = text_maml.method_starts(plain, meta, scratch, cfg.maml.inner_lr)
  sets = text_maml.scenarios(SCENARIOS, text_maml.seen_models(cfg.maml), unseen_targets(spec, cfg))
  out = text_maml.evaluate(cfg.maml, adapt, starts, sets, st.can_host, st.rngs["tasks"], st.rngs["adapt"])
  out["params"] = {"maml": meta["params"], "maml_inner_lr": meta["lr"], "no_adapt": plain}
  return out


def run(cfg: MamlConfig, spec: SceneSpec, key, target_vec=None) -> dict:
  """One seed, start to end (begin, all N meta-updates, finish); vmap it over keys for several:
  {**finish's, "curves": {"inner_success", "outer_success", "plain_success"} (N,)}."""
  st, curves = advance(cfg, spec, begin(cfg, spec, key, target_vec), cfg.maml.iterations)
  return {**finish(cfg, spec, st), "curves": curves}


FIELDS = {"success": "%", "steps": "steps"}  # steps count 10 for a miss


def summarise(results: dict) -> dict:
  """summary.json's body (text_maml.summarise): success@10 and steps after adaptation per method and scenario,
  MAML's paired claims on success."""
  return text_maml.summarise(results, SCENARIOS, tuple(FIELDS), ("success",))


def table(summary: dict, cfg: MamlConfig) -> str:
  """table.md (jaxnav.tables.table): success@10 (%) and steps per scenario and method, MAML's paired claims."""
  title = (
    f"# keys text-MAML: success@10 (%) and steps after {cfg.maml.adapt_updates} adaptation updates of "
    f"{cfg.maml.trajectories} episodes (no_adapt: none), {cfg.maml.eval_tasks} test tasks × "
    f"{cfg.maml.task_episodes} episodes per scenario"
  )
  return tables.table(summary, SCENARIOS, FIELDS, ("success",), title)


def ablation_table(by_encoding: dict) -> str:
  """Markdown: text-MAML's target-encoding ablation, success@10 (%, ± 95 %) per scenario for word vectors vs one-hot
  targets."""
  encodings = list(by_encoding)
  lines = [
    "| scenario | method | " + " | ".join(f"{e} targets" for e in encodings) + " |",
    "|---|---|" + "---|" * len(encodings),
  ]
  for scenario in SCENARIOS:
    for method in ("no_adapt", "maml"):
      cells = [
        tables.percent(s[method][scenario]["success"], s[method][scenario]["success_ci"]) for s in by_encoding.values()
      ]
      lines.append(f"| {scenario} | {method} | " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"
