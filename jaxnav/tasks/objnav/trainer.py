"""The objnav trainer in PureJaxRL's shape: B auto-resetting MJX envs per seed, n-step rollouts in `lax.scan`, GAE,
an A2C or PPO update with the project's clipped Adam — one jitted program, vmapped over seeds.

A2C is A3C (SAVN's and MGRL's algorithm) made synchronous: A3C's workers each collect t_max steps with the current
parameters and apply their gradient asynchronously; here the B envs collect their t_max steps with the same
parameters and one gradient of the summed losses is applied. That removes A3C's staleness (a worker's gradient
computed on parameters others have moved) and nothing else: the loss, the n-step returns and the exploration by
many decorrelated envs are the same (Wu et al. 2017's A2C; A3C's paper found the asynchrony a device for CPU
throughput, not a source of the results).
"""
import dataclasses
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from jaxnav import optim, priors
from jaxnav.algos import actor_critic as ac
from jaxnav.envs.objnav import STEP_PENALTY, SUCCESS_REWARD, ObjectNav
from jaxnav.nn.actor_critic import make_actor_critic
from jaxnav.spec import SceneSpec
from jaxnav.tasks.objnav.config import ObjNavConfig
from jaxnav.tasks.objnav.splits import held_out, layout_keys, optimal_distance
from jaxnav.wrappers.autoreset import AutoReset, Pool, VecState

CURVES = ("episodes", "success", "spl", "return", "length", "policy_loss", "value_loss", "entropy")


class Carry(NamedTuple):
  """The env side between steps, per seed: (B, ...) leaves."""
  obs: dict
  vstate: VecState
  core: tuple               # the actor-critic's recurrent state after the last step
  prev_action: jax.Array    # (B,) int32; num_actions ('none') where an episode begins
  start: jax.Array          # (B,) bool: an episode begins at the next step (its core is zeroed)
  pose: jax.Array           # (B, 2) where the robot stands
  metres: jax.Array         # (B,) driven so far in this episode (SPL's path length)


class Transition(NamedTuple):
  """One step of a rollout: (T, B) leaves (obs: (T, B, ...))."""
  obs: dict
  prev_action: jax.Array
  start: jax.Array
  action: jax.Array
  log_prob: jax.Array
  value: jax.Array
  reward: jax.Array
  done: jax.Array
  success: jax.Array
  spl: jax.Array
  steps: jax.Array


class TrainState(NamedTuple):
  """Every seed's training state (leading axis S) between chunks of updates; what a resumable checkpoint holds."""
  params: dict
  opt_state: dict
  env: Carry
  key: jax.Array
  update: jax.Array         # () int32, updates done (the same for every seed)


AXES = TrainState(0, 0, 0, 0, None)


class Tasks(NamedTuple):
  """The training tasks: the auto-reset pool, each task's optimal path (P,) metres (for SPL), and the prior
  graphs counted in the first training houses."""
  pool: Pool
  optimal: jax.Array
  graphs: priors.Graphs


class Trainer(NamedTuple):
  """tasks() -> Tasks; init(key, tasks) -> TrainState; run(state, n, tasks) -> (state, curves {name: (S, n)}) with
  n static; rollout(params, carry, key, pool, optimal) -> (carry, Transition (T, B), last value (B,)), one seed's
  T steps without the update (the bench profiles it). `env` and `net` are the training env and the actor-critic."""
  tasks: Callable
  init: Callable
  run: Callable
  rollout: Callable
  env: ObjectNav
  net: object


def with_horizon(spec: SceneSpec, steps: int) -> SceneSpec:
  """The spec with episodes cut at `steps` env steps."""
  return dataclasses.replace(spec, actions={**spec.actions, "max_steps": steps})


def make_env(cfg: ObjNavConfig, spec: SceneSpec, horizon: int) -> ObjectNav:
  spec = with_horizon(spec, horizon)
  return ObjectNav(spec, spec.ruleset(cfg.scenes.ruleset))


def make_net(cfg: ObjNavConfig, spec: SceneSpec, num_actions: int, agent: str = "a2c", targets=None):
  n = cfg.network
  return make_actor_critic(spec, num_actions, n.hidden, n.core, n.class_dim, agent, targets)


def training_params(env: ObjectNav, cfg: ObjNavConfig, n: int):
  """The first n training tasks (layout seeds 0 .. n−1, trained targets): EnvParams (n, ...)."""
  allowed = ~held_out(env.spec, cfg.scenes.held_out_targets)
  return jax.vmap(lambda k: env.sample_params(k, allowed))(layout_keys(0, n))


def prior_graphs(cfg: ObjNavConfig, spec: SceneSpec, layouts) -> priors.Graphs:
  """The graph agents' priors, counted in the first `prior_houses` of the training layouts (H, ...)."""
  P = cfg.priors
  first = jax.tree_util.tree_map(lambda x: x[:P.prior_houses], layouts)
  return priors.build(priors.count(spec, first), P.room_threshold, P.near_threshold, P.min_share_of_houses)


def training_tasks(env: ObjectNav, cfg) -> Tasks:
  """The training pool (layout seeds 0 .. pool−1, trained targets), each task's optimal metres, the priors."""
  params = training_params(env, cfg, cfg.scenes.pool)
  return Tasks(AutoReset(env).pool_of(params), jax.vmap(lambda p: optimal_distance(env.spec, p))(params),
               prior_graphs(cfg, env.spec, params.layout))


def run_name(algo: str, agent: str) -> str:
  """How a trained (algorithm, agent) pair is named in summaries and checkpoints: the graph agent's name under
  A2C (the papers' algorithm), the algorithm's for the plain network, both joined otherwise."""
  if agent == "a2c":
    return algo
  return agent if algo == "a2c" else f"{agent}_{algo}"


def replay(net, params, core, obs, prev_action, start):
  """The actor-critic over a (T, b) stretch of steps from recurrent state `core`: (logits (T, b, A), values (T, b)).
  A feed-forward core needs no scan: one batched call."""
  if not jax.tree_util.tree_leaves(core):
    _, logits, values = net.apply(params, core, obs, prev_action)
    return logits, values

  def f(core, x):
    obs, prev, begin = x
    core, logits, value = net.apply(params, net.reset(core, begin), obs, prev)
    return core, (logits, value)
  _, (logits, values) = jax.lax.scan(f, core, (obs, prev_action, start))
  return logits, values


def shard_local_minibatches(key, xs, batch: int, minibatches: int, shards: int):
  """PPO's shuffled minibatches of whole env sequences: xs (pytree of (T, B, ...)) -> (M, T, B/M, ...). Each shard
  of the env batch (--devices splits it in `shards` blocks) is permuted within itself and every minibatch takes an
  equal share of each block, so the shuffle moves no data between devices (a global permutation gathers it all)."""
  per = batch // shards

  def split(x):  # (T, B, ...) -> (M, T, shards · per/M, ...), each shard's envs permuted within it
    blocks = x.reshape(x.shape[:1] + (shards, per) + x.shape[2:])
    perms = jax.vmap(lambda k: jax.random.permutation(k, per))(jax.random.split(key, shards))  # (shards, per)
    blocks = jax.vmap(lambda b, i: b[:, i], (1, 0), 1)(blocks, perms)                         # (T, shards, per)
    blocks = blocks.reshape(x.shape[:1] + (shards, minibatches, per // minibatches) + x.shape[2:])
    return jnp.moveaxis(blocks, 2, 0).reshape((minibatches, x.shape[0], batch // minibatches) + x.shape[2:])
  return jax.tree_util.tree_map(split, xs)


def make_trainer(cfg: ObjNavConfig, spec: SceneSpec, algo: str = "a2c", env: ObjectNav | None = None,
                 shards: int = 1, agent: str = "a2c") -> Trainer:
  """The trainer of one algorithm and agent; `env` replaces the default training env (tests: a tiny fixed
  house); `shards`: the devices the env batch is split over (PPO shuffles within each one's envs)."""
  env = env if env is not None else make_env(cfg, spec, cfg.scenes.train_horizon)
  auto, L = AutoReset(env), cfg.learning
  net = make_net(cfg, env.spec, env.num_actions, agent, env.target_names)
  opt = optim.clipped(optim.adam(L.lr), L.max_grad_norm)
  B, T, A = cfg.envs, cfg.rollout, env.num_actions
  vstep = jax.vmap(auto.step, in_axes=(0, 0, 0, None))

  def init_seed(key, pool: Pool, graphs: priors.Graphs):
    k_params, k_tasks, k_run = jax.random.split(key, 3)
    params = net.with_prior(net.init(k_params), graphs)
    task = jax.random.randint(k_tasks, (B,), 0, jax.tree_util.tree_leaves(pool.params)[0].shape[0])
    obs, state = jax.tree_util.tree_map(lambda x: x[task], (pool.obs, pool.state))
    carry = Carry(obs, VecState(state, task), net.initial_carry((B,)), jnp.full(B, A), jnp.ones(B, bool),
                  pool.params.layout.spawn[task, :2], jnp.zeros(B))
    return TrainState(params, opt.init(params), carry, k_run, jnp.zeros((), jnp.int32))

  def init(key, tasks: Tasks):
    return jax.vmap(init_seed, (0, None, None), AXES)(jax.random.split(key, cfg.seeds), tasks.pool, tasks.graphs)

  def rollout(params, carry: Carry, key, pool: Pool, optimal):
    def step(c: Carry, k):
      k_act, k_env = jax.random.split(k)
      core, logits, value = net.apply(params, net.reset(c.core, c.start), c.obs, c.prev_action)
      action = jax.random.categorical(k_act, logits)
      obs, vstate, reward, done, info = vstep(jax.random.split(k_env, B), c.vstate, action, pool)
      here = info["pose"][:, :2]  # the finished episode's last pose where done
      metres = c.metres + jnp.linalg.norm(here - c.pose, axis=-1)
      best = optimal[c.vstate.task]
      spl = jnp.where(info["success"], best / jnp.maximum(jnp.maximum(best, metres), 1e-6), 0.0)
      nxt = Carry(obs, vstate, core, jnp.where(done, A, action), done,
                  jnp.where(done[:, None], pool.params.layout.spawn[vstate.task, :2], here), jnp.where(done, 0.0, metres))
      return nxt, Transition(c.obs, c.prev_action, c.start, action, ac.log_prob(logits, action), value, reward, done,
                             info["success"], spl, info["steps"])
    carry_out, traj = jax.lax.scan(step, carry, jax.random.split(key, T))
    _, _, last_value = net.apply(params, net.reset(carry_out.core, carry_out.start), carry_out.obs,
                                 carry_out.prev_action)
    return carry_out, traj, last_value

  def a2c(params, opt_state, core, traj: Transition, adv, ret, key):
    del key
    def loss(p):
      logits, values = replay(net, p, core, traj.obs, traj.prev_action, traj.start)
      return ac.a2c_loss(logits, values, traj.action, adv, ret, L.value_coef, L.entropy)
    grads, metrics = jax.grad(loss, has_aux=True)(params)
    params, opt_state = opt.update(grads, opt_state, params)
    return params, opt_state, metrics

  def ppo(params, opt_state, core, traj: Transition, adv, ret, key):
    def minibatch(c, sub):
      params, opt_state = c

      def loss(p):
        t, a, r, sub_core = sub
        sub_core = jax.tree_util.tree_map(lambda x: x[0], sub_core)  # the core at the rollout's start
        logits, values = replay(net, p, sub_core, t.obs, t.prev_action, t.start)
        return ac.ppo_loss(logits, values, t.action, t.log_prob, t.value, a, r, L.clip, L.value_coef, L.entropy)
      grads, metrics = jax.grad(loss, has_aux=True)(params)
      params, opt_state = opt.update(grads, opt_state, params)
      return (params, opt_state), metrics

    def epoch(c, k):
      first_core = jax.tree_util.tree_map(lambda x: x[None], core)  # (1, B, h): shuffled along with the steps
      return jax.lax.scan(minibatch, c, shard_local_minibatches(k, (traj, adv, ret, first_core), B, L.minibatches,
                                                                shards))
    (params, opt_state), metrics = jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, L.epochs))
    return params, opt_state, {k: v.mean() for k, v in metrics.items() if k != "clip_fraction"}

  learn = {"a2c": a2c, "ppo": ppo}[algo]

  def update(state: TrainState, tasks: Tasks):
    k_roll, k_learn, key = jax.random.split(state.key, 3)
    env_out, traj, last_value = rollout(state.params, state.env, k_roll, tasks.pool, tasks.optimal)
    adv, ret = ac.gae(traj.reward, traj.value, traj.done, last_value, L.gamma, L.gae_lambda)
    params, opt_state, losses = learn(state.params, state.opt_state, state.env.core, traj, adv, ret, k_learn)
    params = net.learn_structure(params, traj.obs, traj.start)  # MGRL's graph grows with what it saw
    done = traj.done
    ended = jnp.maximum(done.sum(), 1)
    per_episode = lambda x: jnp.sum(jnp.where(done, x, 0.0)) / ended  # noqa: E731
    curves = {"episodes": done.sum().astype(jnp.float32), "success": per_episode(traj.success),
              "spl": per_episode(traj.spl),
              "return": per_episode(STEP_PENALTY * traj.steps + SUCCESS_REWARD * traj.success),
              "length": per_episode(traj.steps), **{k: losses[k] for k in ("policy_loss", "value_loss", "entropy")}}
    return state._replace(params=params, opt_state=opt_state, env=env_out, key=key), curves

  def run(state: TrainState, n: int, tasks: Tasks):
    """The next `n` updates of every seed (n static)."""
    def seed(s):
      return jax.lax.scan(lambda st, _: update(st, tasks), s, None, length=n)
    state, curves = jax.vmap(seed, (AXES,), (AXES, 0))(state)
    return state._replace(update=state.update + n), curves

  return Trainer(lambda: training_tasks(env, cfg), init, run, rollout, env, net)


def make_train(cfg: ObjNavConfig, spec: SceneSpec, algo: str = "a2c", agent: str = "a2c"):
  """train(key) -> (params (S, ...), curves {name: (S, updates)}): the whole training in one program."""
  trainer = make_trainer(cfg, spec, algo, agent=agent)

  def train(key):
    tasks = trainer.tasks()
    state, curves = trainer.run(trainer.init(key, tasks), cfg.updates, tasks)
    return state.params, curves
  return train

