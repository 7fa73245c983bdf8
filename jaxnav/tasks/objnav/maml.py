"""text-MAML in the MJX houses: meta-train a word-vector-targeted navigator over tasks (Algorithm 1), adapt it to
unfamiliar tasks with a few policy-gradient steps (Algorithm 2), and the vmapped (N, α, β) grid of its §IV.

A task is (scene type, target): a scene type is a placement model (where targets lie), its episodes are houses of
that model holding the target. Meta-training draws tasks from the training models × trained targets; the three
scenarios then adapt to held-out targets in seen scene types (`unseen_target`), trained targets under new placement
models (`unseen_scene_type`) or both (`both_unseen`), in houses no method trained in (scored on episodes that need
a search), against the episodic A2C agent without adaptation (`no_adapt`), the same agent fine-tuned with the same
budget (`finetune`) and a blank network trained on the task alone (`scratch`); with a navigating start (a
PPO-trained network) the meta-training and the plain agent both continue from it. The inner loss is the episodic
A2C loss of K fresh episodes played by the parameters being adapted (jaxnav.algos.maml samples inside the loss);
every episode of a batch is one vmap. The study's design, Algorithms 1 and 2 and the summary are
jaxnav.algos.text_maml's; this module supplies the houses, the episodes (`sample`, `play`), the loss and the greedy
score, as module-level functions of (cfg, env, net, ...): bind them with functools.partial, vmap over seeds and grid
points.
"""

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim
from jaxnav import world as world_lib
from jaxnav.algos import text_maml
from jaxnav.envs.objnav import EnvParams, ObjectNav
from jaxnav.fit import LearnerState
from jaxnav.geodesic import success_distance
from jaxnav.layout import categorical, sample_layout
from jaxnav.spec import SceneSpec
from jaxnav.splits import held_out, task_distance
from jaxnav.tasks.objnav import savn
from jaxnav.tasks.objnav.config import MetaConfig

SCENARIOS = ("unseen_target", "unseen_scene_type", "both_unseen")
PLAIN = savn.Adaptation(times=0)  # episodes that do not adapt while they run: episodic A2C


def scene_types(spec: SceneSpec, cfg: MetaConfig) -> np.ndarray:
  """(M, T, F): the training scene types' placement models, then the unseen ones (the keys study's models)."""
  return text_maml.model_stack(
    spec, cfg.model_seed, cfg.maml.train_models, cfg.maml.unseen_model_seed, cfg.maml.unseen_models, cfg.model_support
  )


class Houses(NamedTuple):
  """H houses of each of M scene types: layouts and geoms (M, H, ...), which targets each holds (M, H, T), and for
  which of them its task needs a search (M, H, T): the nearest success viewpoint at least `min_moves` moves from
  the spawn, the target out of view there (the objnav study's evaluation tasks; SAVN and text-MAML report L ≥ 5)."""

  layout: object
  geoms: object
  hosts: jax.Array
  search: jax.Array


def unseen_targets(spec: SceneSpec, cfg: MetaConfig) -> np.ndarray:
  """(T,) bool: the held-out targets."""
  return held_out(spec, cfg.scenes.held_out_targets)


def houses(cfg: MetaConfig, env: ObjectNav, key) -> Houses:
  """cfg.houses houses of each scene type (its placement model), with the targets each holds and those whose task
  needs a search (every hosted target with --min-moves 0)."""
  spec = env.spec
  rules = jnp.asarray(scene_types(spec, cfg))  # (M, T, F)
  targets = jnp.arange(spec.num_targets)

  def one(k, r):
    layout = sample_layout(k, spec, r)
    geoms = world_lib.layout_geoms(spec, layout)
    hosts = jnp.any(layout.target_mask[:, None] & (layout.target_class[:, None] == targets), 0)
    if not cfg.scenes.min_moves:
      return layout, geoms, hosts, hosts
    moves, visible = jax.vmap(lambda t: task_distance(env, EnvParams(layout, geoms, t)))(targets)  # (T,) each
    return layout, geoms, hosts, hosts & (moves >= cfg.scenes.min_moves) & ~visible

  per_model = lambda k, r: jax.vmap(lambda kk: one(kk, r))(jax.random.split(k, cfg.houses))  # noqa: E731
  return Houses(*jax.vmap(per_model)(jax.random.split(key, rules.shape[0]), rules))


def training_weights(cfg: MetaConfig, spec: SceneSpec, h: Houses, search: bool = False):
  """(M, T) weights of the meta-training tasks: seen scene types, trained targets, held by some house (`search`:
  by some house whose task needs a search: the validation tasks)."""
  hosts = h.search if search else h.hosts
  return text_maml.task_weights(hosts, text_maml.seen_models(cfg.maml), ~unseen_targets(spec, cfg))


class Batch(NamedTuple):
  """n episodes of one task: which of its scene type's houses each plays in, and the keys of their starts and of
  the policy's actions."""

  task: jax.Array  # (2,) int32: (scene type, target)
  house: jax.Array  # (n,) int32: a house of the scene type holding the target
  starts: jax.Array  # (n,) keys of the resets
  act: jax.Array  # () key of the sampled actions


def sample(h: Houses, key, task, n: int, search: bool = False) -> Batch:
  """n episodes of task (model, target) in houses of that model holding the target (`search`: only those whose
  task needs a search; the scores')."""
  k_house, k_start, k_act = jax.random.split(key, 3)
  weights = (h.search if search else h.hosts)[task[0], :, task[1]].astype(jnp.float32)
  house = jax.vmap(lambda k: categorical(k, weights))(jax.random.split(k_house, n))
  return Batch(task, house, jax.random.split(k_start, n), k_act)


def play(env: ObjectNav, net, theta, batch: Batch, h: Houses, mode: int):
  """Play a batch's episodes: (Step (n, H), optimal metres (n,))."""
  m, t = batch.task[0], batch.task[1]
  params = EnvParams(
    layout=jax.tree_util.tree_map(lambda x: x[m, batch.house], h.layout),
    geoms=jax.tree_util.tree_map(lambda x: x[m, batch.house], h.geoms),
    target=jnp.full(batch.house.shape, t),
  )
  obs, state = jax.vmap(env.reset)(batch.starts, params)
  steps, _ = savn.play(env, net, PLAIN, theta, None, params, obs, state, batch.act, mode, env.spec.actions["max_steps"])
  return steps, jax.vmap(lambda p: success_distance(env.spec, p, p.layout.spawn[:2]))(params)


def outcome(steps, optimal):
  """() success rate and SPL of played episodes."""
  played = savn.episodes_of(steps)
  return played.success.astype(jnp.float32).mean(), savn.spl(played, optimal).mean()


def loss(cfg: MetaConfig, env: ObjectNav, net, h: Houses, theta, batch: Batch):
  """The inner (and outer) loss: the batch played by stop_gradient(θ), its A2C loss replayed with θ."""
  steps, optimal = play(env, net, jax.lax.stop_gradient(theta), batch, h, 1)
  value, metrics = savn.meta_loss(net, PLAIN, {"net": theta, "loss": None}, steps, cfg.learning)
  success, spl = outcome(steps, optimal)
  return value, {**metrics, "success": success, "spl": spl}


def actions_played(steps) -> jax.Array:
  """(n,) uint32: a hash of each episode's action sequence (steps (n, H)), to tell which episodes an adaptation
  changed (two sequences alike hash alike; different ones almost never do)."""
  powers = jnp.cumprod(jnp.full(steps.action.shape[-1], 31, jnp.uint32))  # wraps around: a polynomial hash
  codes = jnp.where(steps.alive, steps.action.astype(jnp.uint32) + 1, 0)
  return jnp.sum(codes * powers, -1, dtype=jnp.uint32)


def score(cfg: MetaConfig, env: ObjectNav, net, h: Houses, theta, key, task) -> dict:
  """{"success", "spl", "actions" (n,) actions_played} of the greedy policy on `task_episodes` episodes of the task
  that need a search (the same ones for a key)."""
  steps, optimal = play(env, net, theta, sample(h, key, task, cfg.maml.task_episodes, True), h, 0)
  success, spl = outcome(steps, optimal)
  return {"success": success, "spl": spl, "actions": actions_played(steps)}


def init(net, key, alpha, beta, start=None) -> LearnerState:
  """One seed's meta-parameters {"params", "lr"} and plain agent, with their Adam(β) states, both from `start` (a
  navigating network's parameters; None: a fresh network); α may be traced (the grid)."""
  k_net, k_run = jax.random.split(key)
  theta = net.init(k_net) if start is None else start
  opt = optim.adam(beta)
  meta, meta_opt = text_maml.meta_init(theta, alpha, opt)
  return LearnerState(
    {"maml": meta, "plain": theta}, {"maml": meta_opt, "plain": opt.init(theta)}, k_run, jnp.zeros((), jnp.int32)
  )


def advance(cfg: MetaConfig, env: ObjectNav, net, state: LearnerState, n: int, h: Houses, beta):
  """The next n meta-updates (Algorithm 1) and n updates of the plain agent on as many episodes of the same kind of
  tasks (n static): (state, curves (n,)); β may be traced (a vmapped grid)."""
  opt = optim.clipped(optim.adam(beta), cfg.learning.max_grad_norm)
  keys = jax.vmap(lambda u: jax.random.split(jax.random.fold_in(state.key, u)))(state.update + jnp.arange(n))
  meta, plain, curves = text_maml.train(
    cfg.maml,
    partial(loss, cfg, env, net, h),
    partial(sample, h),
    opt,
    training_weights(cfg, env.spec, h),
    (state.params["maml"], state.opt_state["maml"]),
    (state.params["plain"], state.opt_state["plain"]),
    keys[:, 0],
    keys[:, 1],
  )
  return state._replace(
    params={"maml": meta[0], "plain": plain[0]},
    opt_state={"maml": meta[1], "plain": plain[1]},
    update=state.update + n,
  ), curves


def adapt(cfg: MetaConfig, env: ObjectNav, net, h: Houses, validation: Houses | None = None):
  """Algorithm 2 in houses h: adapt(key, params, lr, task) -> {"success", "spl", "actions"} (P, ...), greedy; with
  `validation` houses (and --adapt-stop validation), also the task's score on episodes in those, where Algorithm 2
  stops."""
  return partial(
    text_maml.adapt_and_score,
    cfg.maml,
    partial(loss, cfg, env, net, h),
    partial(sample, h),
    partial(score, cfg, env, net, h),
    validation=partial(score, cfg, env, net, validation) if stops_on(cfg, validation) else None,
  )


def evaluate(
  cfg: MetaConfig, env: ObjectNav, net, params, key, h: Houses, init_key, validation: Houses | None = None, lrs=None
):
  """Every method on each scenario's test tasks (the same tasks and episodes for every method), adapting in houses
  h (stopping on `validation` houses' episodes of the task, see adapt) with α = lrs {"finetune", "maml"} (chosen
  on validation; None: --inner-lr, and maml's own): {scenario: {method: {field: (tasks, P, ...)}}, "tasks":
  (tasks, 2)}."""
  finetune_lr, maml_lr = (cfg.maml.inner_lr, None) if lrs is None else (lrs["finetune"], lrs["maml"])
  starts = text_maml.method_starts(params["plain"], params["maml"], net.init(init_key), finetune_lr, maml_lr)
  sets = text_maml.scenarios(SCENARIOS, text_maml.seen_models(cfg.maml), unseen_targets(env.spec, cfg))
  k_tasks, k_adapt = jax.random.split(key)
  play = adapt(cfg, env, net, h, validation)
  return text_maml.evaluate(cfg.maml, play, starts, sets, test_hosts(cfg, h, validation), k_tasks, k_adapt)


def test_hosts(cfg: MetaConfig, h: Houses, validation: Houses | None) -> jax.Array:
  """(M, H, T) the test houses whose task needs a search; where Algorithm 2 stops on validation, only for the tasks
  some validation house also holds that way (a task with no validation episodes could never stop late)."""
  if not stops_on(cfg, validation):
    return h.search
  return h.search & validation.search.any(1, keepdims=True)


def stops_on(cfg: MetaConfig, validation: Houses | None) -> bool:
  """Algorithm 2 stops on the `validation` houses' episodes (--adapt-stop validation, and houses given)."""
  return validation is not None and cfg.adapt_stop == "validation"


def lr_curves(cfg: MetaConfig, env: ObjectNav, net, params, key, h: Houses, lrs) -> dict:
  """{"finetune", "maml"}: (A, P) Algorithm 2's validation success curves with each α of `lrs` (A,), from the
  plain agent and from the meta-trained parameters, on new tasks of the training kind (seen scene types and
  targets) in validation houses h."""
  curves = partial(text_maml.validation_curves, cfg.maml, adapt(cfg, env, net, h))
  weights = training_weights(cfg, env.spec, h, True)
  return {
    "finetune": curves(params["plain"], lrs, weights, key),
    "maml": curves(params["maml"]["params"], lrs, weights, key),
  }


def validate(cfg: MetaConfig, env: ObjectNav, net, meta, key, h: Houses):
  """text-MAML §IV's grid criterion: success after adaptation on new tasks of the training kind (seen scene types
  and targets, in validation houses, scored on episodes that need a search)."""
  return text_maml.validate(cfg.maml, adapt(cfg, env, net, h), meta, training_weights(cfg, env.spec, h, True), key)
