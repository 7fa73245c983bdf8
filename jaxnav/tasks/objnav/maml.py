"""text-MAML in the MJX houses: meta-train a word-vector-targeted navigator over tasks (Algorithm 1), adapt it to
unfamiliar tasks with a few policy-gradient steps (Algorithm 2), and the vmapped (N, α, β) grid of its §IV.

A task is (scene type, target): a scene type is a placement model (where targets lie), its episodes are houses of
that model holding the target. Meta-training draws tasks from the training models × trained targets; the three
scenarios then adapt to held-out targets in seen scene types (`unseen_target`), trained targets under new placement
models (`unseen_scene_type`) or both (`both_unseen`), in houses no method trained in, against the episodic A2C
agent without adaptation (`no_adapt`), the same agent fine-tuned with the same budget (`finetune`) and a blank
network trained on the task alone (`scratch`). The inner loss is the episodic A2C loss of K fresh episodes played
by the parameters being adapted (jaxnav.algos.maml samples inside the loss); every episode of a batch is one vmap.
Every part is a module-level function of (cfg, env, net, ...): bind them with functools.partial, vmap over seeds and
grid points.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim
from jaxnav import world as world_lib
from jaxnav.algos import maml, text_maml
from jaxnav.envs.objnav import EnvParams, ObjectNav
from jaxnav.layout import categorical, sample_layout
from jaxnav.splits import held_out, optimal_distance
from jaxnav.tasks.objnav import savn

SCENARIOS = ("unseen_target", "unseen_scene_type", "both_unseen")


def scene_types(spec, cfg) -> np.ndarray:
  """(M, T, F): the training scene types' placement models, then the unseen ones (the keys study's models)."""
  return text_maml.model_stack(
    spec, cfg.model_seed, cfg.maml.train_models, cfg.maml.unseen_model_seed, cfg.maml.unseen_models, cfg.model_support
  )


class Houses(NamedTuple):
  """H houses of each of M scene types: layouts and geoms (M, H, ...), and which targets each holds (M, H, T)."""

  layout: object
  geoms: object
  hosts: jax.Array


class MetaState(NamedTuple):
  """One seed's state between chunks of meta-training (what a resumable checkpoint holds)."""

  params: dict  # {"maml": {"params": θ, "lr": α}, "plain": the episodic A2C agent's}
  opt_state: dict
  key: jax.Array
  update: jax.Array  # () int32, shared by the seeds and the grid


AXES = MetaState(0, 0, 0, None)


def seen_models(cfg) -> np.ndarray:
  """(M,) bool: the meta-training scene types."""
  return np.arange(cfg.maml.train_models + cfg.maml.unseen_models) < cfg.maml.train_models


def unseen_targets(spec, cfg) -> np.ndarray:
  """(T,) bool: the held-out targets."""
  return held_out(spec, cfg.scenes.held_out_targets)


def houses(cfg, spec, key) -> Houses:
  """cfg.houses houses of each scene type (its placement model), with the targets each holds."""
  rules = jnp.asarray(scene_types(spec, cfg))  # (M, T, F)

  def one(k, r):
    layout = sample_layout(k, spec, r)
    hosts = jnp.any(layout.target_mask[:, None] & (layout.target_class[:, None] == jnp.arange(spec.num_targets)), 0)
    return layout, world_lib.layout_geoms(spec, layout), hosts

  per_model = lambda k, r: jax.vmap(lambda kk: one(kk, r))(jax.random.split(k, cfg.houses))  # noqa: E731
  return Houses(*jax.vmap(per_model)(jax.random.split(key, rules.shape[0]), rules))


def training_weights(cfg, spec, h: Houses):
  """(M, T) weights of the meta-training tasks: seen scene types, trained targets, held by some house."""
  return text_maml.task_weights(h.hosts, seen_models(cfg), ~unseen_targets(spec, cfg))


def play(env: ObjectNav, net, theta, key, task, h: Houses, n: int, mode: int):
  """n episodes of task (model, target) in houses of that model holding it: (Step (n, H), optimal metres (n,))."""
  episodic = savn.make_episodic(env, net, savn.Adaptation(times=0))
  m, t = task[0], task[1]
  k_house, k_play = jax.random.split(key)
  pick = jax.vmap(lambda k: categorical(k, h.hosts[m, :, t].astype(jnp.float32)))(jax.random.split(k_house, n))
  params = EnvParams(
    layout=jax.tree_util.tree_map(lambda x: x[m, pick], h.layout),
    geoms=jax.tree_util.tree_map(lambda x: x[m, pick], h.geoms),
    target=jnp.full(n, t),
  )
  obs, state = jax.vmap(env.reset)(jax.random.split(k_play, n), params)
  steps, _ = episodic.play(theta, None, params, obs, state, k_play, mode, env.spec.actions["max_steps"])
  return steps, jax.vmap(lambda p: optimal_distance(env.spec, p))(params)


def outcome(steps, optimal):
  """() success rate and SPL of played episodes."""
  played = savn.episodes_of(steps)
  return played.success.astype(jnp.float32).mean(), savn.spl(played, optimal).mean()


def loss(cfg, env: ObjectNav, net, theta, batch, h: Houses):
  """The inner (and outer) loss: K episodes sampled from stop_gradient(θ), their A2C loss replayed with θ."""
  key, task = batch
  steps, optimal = play(env, net, jax.lax.stop_gradient(theta), key, task, h, cfg.maml.trajectories, 1)
  episodic = savn.make_episodic(env, net, savn.Adaptation(times=0))
  value, metrics = savn.meta_loss(episodic, {"net": theta, "loss": None}, steps, cfg.learning)
  success, spl = outcome(steps, optimal)
  return value, {**metrics, "success": success, "spl": spl}


def init(net, key, alpha, beta) -> MetaState:
  """One seed's meta-parameters {"params", "lr"} and plain agent, with their Adam(β) states; α may be traced (the
  grid)."""
  k_net, k_run = jax.random.split(key)
  theta = net.init(k_net)
  meta = {"params": theta, "lr": maml.inner_lr(theta, alpha, per="leaf")}
  opt = optim.adam(beta)
  return MetaState(
    {"maml": meta, "plain": theta},
    {"maml": opt.init(meta), "plain": opt.init(theta)},
    k_run,
    jnp.zeros((), jnp.int32),
  )


def advance(cfg, env: ObjectNav, net, state: MetaState, n: int, h: Houses, beta):
  """The next n meta-updates (Algorithm 1) and n updates of the plain agent on as many episodes of the same kind of
  tasks (n static): (state, curves (n,)); β may be traced (a vmapped grid)."""
  tm = cfg.maml
  loss_h = lambda p, b: loss(cfg, env, net, p, b, h)  # noqa: E731
  opt = optim.clipped(optim.adam(beta), cfg.learning.max_grad_norm)
  meta_update = maml.make_meta_update(loss_h, opt, first_order=tm.first_order, learn_lr=tm.learn_inner_lr)
  weights = training_weights(cfg, env.spec, h)
  B, k = tm.meta_batch, tm.inner_steps

  def plain_loss(p, batches):
    values, metrics = jax.vmap(lambda b: loss_h(p, b))(batches)
    return values.mean(), metrics

  def step(carry, key):
    (meta, meta_opt), (plain, plain_opt) = carry
    k_task, k_in, k_out, k_plain = jax.random.split(key, 4)
    tasks = text_maml.sample_tasks(k_task, weights, B)
    inner = (jax.random.split(k_in, (B, k)), jnp.repeat(tasks[:, None], k, 1))
    meta, meta_opt, m = meta_update(meta, meta_opt, inner, (jax.random.split(k_out, B), tasks))
    every = (jax.random.split(k_plain, B * (k + 1)), jnp.repeat(tasks, k + 1, 0))  # as many episodes
    plain, plain_opt, pm = optim.step(plain_loss, opt)(plain, plain_opt, every)
    return ((meta, meta_opt), (plain, plain_opt)), {
      "inner_success": m["inner"]["success"][:, 0].mean(),
      "outer_success": m["outer"]["success"].mean(),
      "plain_success": pm["success"].mean(),
    }

  keys = jax.vmap(lambda u: jax.random.fold_in(state.key, u))(state.update + jnp.arange(n))
  carry = ((state.params["maml"], state.opt_state["maml"]), (state.params["plain"], state.opt_state["plain"]))
  ((meta, meta_opt), (plain, plain_opt)), curves = jax.lax.scan(step, carry, keys)
  return state._replace(
    params={"maml": meta, "plain": plain}, opt_state={"maml": meta_opt, "plain": plain_opt}, update=state.update + n
  ), curves


def adapt_and_score(cfg, env: ObjectNav, net, key, theta, lr, task, h: Houses):
  """Algorithm 2 on one task: `adapt_updates` SGD steps of K sampled episodes each; the greedy policy's success
  and SPL on `task_episodes` fresh episodes before each step and after the last: (success, spl) (U + 1,)."""
  loss_h = lambda p, b: loss(cfg, env, net, p, b, h)  # noqa: E731
  k_adapt, k_eval = jax.random.split(key)

  def score(p):
    return outcome(*play(env, net, p, k_eval, task, h, cfg.maml.task_episodes, 0))  # the same episodes each time

  def step(p, k):
    now = score(p)
    p, _ = maml.sgd_step(loss_h, p, lr, (k, task))
    return p, now

  theta, (success, spl) = jax.lax.scan(step, theta, jax.random.split(k_adapt, cfg.maml.adapt_updates))
  last = score(theta)
  return jnp.append(success, last[0]), jnp.append(spl, last[1])


def evaluate(cfg, env: ObjectNav, net, params, key, h: Houses, init_key):
  """Every method on each scenario's test tasks (the same tasks and episodes for every method):
  {scenario: {method: {"success", "spl"} (tasks, U + 1)}, "tasks": (tasks, 2)}."""
  stacked = text_maml.method_starts(params["plain"], params["maml"], net.init(init_key), cfg.maml.inner_lr)
  k_tasks, k_adapt = jax.random.split(key)
  sets = text_maml.scenarios(SCENARIOS, seen_models(cfg), unseen_targets(env.spec, cfg))
  tasks = text_maml.test_tasks(k_tasks, h.hosts, sets, cfg.maml.eval_tasks)
  ks = jax.random.split(k_adapt, tasks.shape[0])
  per_task = jax.vmap(lambda k, t, p, lr: adapt_and_score(cfg, env, net, k, p, lr, t, h), (0, 0, None, None))
  success, spl = jax.vmap(lambda s: per_task(ks, tasks, *s))(stacked)  # (methods, S · tasks, U + 1)
  return text_maml.by_scenario({"success": success, "spl": spl}, tasks, SCENARIOS, cfg.maml.eval_tasks)


def validate(cfg, env: ObjectNav, net, meta, key, h: Houses):
  """text-MAML §IV's grid criterion: success after adaptation on new tasks of the training kind (seen scene types
  and targets, in validation houses)."""
  k_tasks, k_adapt = jax.random.split(key)
  tasks = text_maml.sample_tasks(k_tasks, training_weights(cfg, env.spec, h), cfg.maml.eval_tasks)
  success, _ = jax.vmap(lambda k, t: adapt_and_score(cfg, env, net, k, meta["params"], meta["lr"], t, h))(
    jax.random.split(k_adapt, cfg.maml.eval_tasks), tasks
  )
  return success[:, -1].mean()
