"""The on-policy actor-critic trainer in PureJaxRL's shape (and brax's ppo/train.py): B auto-resetting envs per
seed, n-step rollouts in `lax.scan`, GAE, an A2C or PPO update with the project's clipped Adam — one jitted program,
vmapped over seeds. A task hands it its env (wrapped in `EpisodeStats`), its network and a `Learning` config.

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

from jaxnav import optim
from jaxnav.algos import a2c_ppo as ac
from jaxnav.config import option
from jaxnav.fit import seed_updates
from jaxnav.wrappers.autoreset import AutoReset, Pool, VecState

ALGOS = ("a2c", "ppo")
CURVES = ("episodes", "success", "spl", "return", "length", "policy_loss", "value_loss", "entropy")


@dataclasses.dataclass(frozen=True)
class Learning:
  """The actor-critic update shared by A2C and PPO (SAVN's A3C: γ 0.99, τ 1.0, entropy 0.01, value weight 0.5)."""

  lr: float = option(5e-4, "Adam learning rate")
  gamma: float = option(0.99, "discount")
  gae_lambda: float = option(1.0, "GAE λ (SAVN's τ = 1: n-step returns)")
  entropy: float = option(0.01, "entropy bonus weight")
  value_coef: float = option(0.5, "value-loss weight")
  max_grad_norm: float = option(0.5, "global-norm gradient clipping")
  epochs: int = option(4, "PPO: epochs over each rollout", min=1)
  minibatches: int = option(4, "PPO: minibatches per epoch (they split the envs, keeping sequences whole)", min=1)
  clip: float = option(0.2, "PPO: clipping ε of the ratio and the value")
  a2c_normalise: bool = option(False, "A2C: normalise the advantages over each rollout (PPO does, per minibatch)")
  anneal: bool = option(False, "the learning rate falls linearly from --lr to 0 over the run (cleanrl's anneal_lr)")
  shuffle_blocks: int = option(
    1,
    "PPO: the env batch is shuffled within this many equal blocks, each minibatch taking a share of every block "
    "(a multiple of --devices keeps the shuffle on each device; any --devices gives the same run)",
    min=1,
  )


def minibatch_error(L: Learning, envs: int) -> str | None:
  """PPO's minibatches take an equal share of every shuffle block: one line unless they cut `envs` evenly."""
  if envs % (L.minibatches * L.shuffle_blocks):
    blocks = f" x --shuffle-blocks {L.shuffle_blocks}" if L.shuffle_blocks > 1 else ""
    return f"--minibatches {L.minibatches}{blocks} does not divide --envs {envs}"
  return None


class Budget:
  """A config's training budget, for configs with `env_steps` (per seed), `envs` and `rollout` fields."""

  @property
  def updates(self) -> int:
    """Whole updates of `envs` × `rollout` steps in `env_steps` (at least one)."""
    return max(1, self.env_steps // (self.envs * self.rollout))

  @property
  def steps_per_seed(self) -> int:
    """Env steps each seed trains for: whole updates of envs × rollout."""
    return self.updates * self.envs * self.rollout


def learning_error(L: Learning) -> str | None:
  """The first impossible setting of `L`, as one line (None: all fine)."""
  if not (
    L.lr > 0
    and 0 <= L.gamma <= 1
    and 0 <= L.gae_lambda <= 1
    and L.entropy >= 0
    and L.value_coef >= 0
    and L.max_grad_norm > 0
    and L.clip > 0
  ):
    return (
      "--lr must be positive, --gamma and --gae-lambda within [0, 1], --entropy and --value-coef >= 0, "
      "--max-grad-norm and --clip positive"
    )
  return None


class Carry(NamedTuple):
  """The env side between steps, per seed: (B, ...) leaves."""

  obs: dict
  vstate: VecState
  core: tuple  # the actor-critic's recurrent state after the last step
  prev_action: jax.Array  # (B,) int32; num_actions ('none') where an episode begins
  start: jax.Array  # (B,) bool: an episode begins at the next step (its core is zeroed)


class Transition(NamedTuple):
  """One step of a rollout: (T, B) leaves (obs: (T, B, ...); episode: the EpisodeStats totals, read where done)."""

  obs: dict
  prev_action: jax.Array
  start: jax.Array
  action: jax.Array
  log_prob: jax.Array
  value: jax.Array
  reward: jax.Array
  done: jax.Array
  truncated: jax.Array  # a time-limit cut-off (also done): the return is bootstrapped with final_value
  final_value: jax.Array  # the value of the episode's last observation where it ended (before the auto-reset)
  episode: dict


class TrainState(NamedTuple):
  """Every seed's training state (leading axis S) between chunks of updates; what a resumable checkpoint holds."""

  params: dict
  opt_state: dict
  env: Carry
  key: jax.Array
  update: jax.Array  # () int32, updates done (the same for every seed)


AXES = TrainState(0, 0, 0, 0, None)


class Tasks(NamedTuple):
  """The training tasks: the auto-reset pool (its states hold each task's optimal path) and the prior the network
  starts from (`net.with_prior`; None for a network without one)."""

  pool: Pool
  prior: object


class Trainer(NamedTuple):
  """tasks(params (P, ...), prior) -> Tasks; init(key, tasks) -> TrainState; run(state, n, tasks) -> (state,
  curves {name: (S, n)}) with n static; rollout(params, carry, key, pool) -> (carry, Transition (T, B), last value
  (B,)), one seed's T steps without the update (the bench profiles it). `env` and `net` are the training env and
  the actor-critic."""

  tasks: Callable
  init: Callable
  run: Callable
  rollout: Callable
  env: object
  net: object


def block_minibatches(key, xs, batch: int, minibatches: int, blocks: int):
  """PPO's shuffled minibatches of whole env sequences: xs (pytree of (T, B, ...)) -> (M, T, B/M, ...). The env
  batch is cut into `blocks` contiguous blocks, each permuted within itself, and every minibatch takes an equal share
  of each block. The result does not depend on how the batch is split over devices; where `blocks` is a multiple of
  the devices, the shuffle moves no data between them (a global permutation, blocks = 1, gathers it all)."""
  per = batch // blocks

  def split(x):  # (T, B, ...) -> (M, T, blocks · per/M, ...), each block's envs permuted within it
    parts = x.reshape(x.shape[:1] + (blocks, per) + x.shape[2:])
    perms = jax.vmap(lambda k: jax.random.permutation(k, per))(jax.random.split(key, blocks))  # (blocks, per)
    parts = jax.vmap(lambda b, i: b[:, i], (1, 0), 1)(parts, perms)  # (T, blocks, per)
    parts = parts.reshape(x.shape[:1] + (blocks, minibatches, per // minibatches) + x.shape[2:])
    return jnp.moveaxis(parts, 2, 0).reshape((minibatches, x.shape[0], batch // minibatches) + x.shape[2:])

  return jax.tree_util.tree_map(split, xs)


def episode_curves(traj: Transition) -> dict:
  """The means over the episodes that ended in a rollout of its EpisodeStats totals, and how many ended."""
  done = traj.done
  ended = jnp.maximum(done.sum(), 1)
  out = {k: jnp.sum(jnp.where(done, v, 0.0)) / ended for k, v in traj.episode.items()}
  return {"episodes": done.sum().astype(jnp.float32), **out}


def make_trainer(
  env,
  net,
  learning: Learning,
  algo: str,
  envs: int,
  rollout: int,
  seeds: int,
  updates: int | None = None,
) -> Trainer:
  """The trainer of one algorithm ('a2c' or 'ppo') and network `net` (jaxnav.nn.actor_critic) on `env`, an
  `EpisodeStats`-wrapped env: `envs` auto-resetting envs per seed, `rollout` steps per update, `seeds` vmapped;
  `updates`: the run's length, which `learning.anneal` needs."""
  if algo not in ALGOS:
    raise ValueError(f"algo {algo!r} is unknown (choose from {', '.join(ALGOS)})")
  auto, L = AutoReset(env), learning
  lr = L.lr
  if L.anneal:
    if not updates:
      raise ValueError("learning.anneal needs the run's number of updates")
    steps = updates * (L.epochs * L.minibatches if algo == "ppo" else 1)  # optimizer steps in the run

    def lr(count):  # count: the optimizer step about to be taken, from 1
      return L.lr * jnp.maximum(0.0, 1.0 - (count - 1) / steps)

  opt = optim.clipped(optim.adam(lr), L.max_grad_norm)
  B, T, A = envs, rollout, env.num_actions
  vstep = jax.vmap(auto.step, in_axes=(0, 0, 0, None))
  # the seeds one after another where one CPU device has every core: each seed's env batch already fills them, and
  # a vmap over seeds only makes every matmul a slower batched one (eval/bench/README.md); vmapped on accelerators
  # and over several host devices, where the batched program is the faster one
  in_turn = jax.default_backend() == "cpu" and jax.device_count() == 1

  def tasks(params, prior=None) -> Tasks:
    return Tasks(auto.pool_of(params), prior)

  def init_seed(key, pool: Pool, prior):
    k_params, k_tasks, k_run = jax.random.split(key, 3)
    params = net.with_prior(net.init(k_params), prior)
    task = jax.random.randint(k_tasks, (B,), 0, jax.tree_util.tree_leaves(pool.params)[0].shape[0])
    obs, state = jax.tree_util.tree_map(lambda x: x[task], (pool.obs, pool.state))
    carry = Carry(obs, VecState(state, task), net.initial_carry((B,)), jnp.full(B, A), jnp.ones(B, bool))
    return TrainState(params, opt.init(params), carry, k_run, jnp.zeros((), jnp.int32))

  def init(key, tasks: Tasks):
    return jax.vmap(init_seed, (0, None, None), AXES)(jax.random.split(key, seeds), tasks.pool, tasks.prior)

  def rollout_(params, carry: Carry, key, pool: Pool):
    def step(c: Carry, k):
      k_act, k_env = jax.random.split(k)
      core, logits, value = net.apply(params, net.reset(c.core, c.start), c.obs, c.prev_action)
      action = jax.random.categorical(k_act, logits)
      obs, vstate, reward, done, info = vstep(jax.random.split(k_env, B), c.vstate, action, pool)
      _, _, final_value = net.apply(params, core, info["final_obs"], action)  # used where truncated only
      nxt = Carry(obs, vstate, core, jnp.where(done, A, action), done)
      return nxt, Transition(
        c.obs,
        c.prev_action,
        c.start,
        action,
        ac.log_prob(logits, action),
        value,
        reward,
        done,
        info["truncated"],
        final_value,
        info["episode"],
      )

    carry_out, traj = jax.lax.scan(step, carry, jax.random.split(key, T))
    start_core = net.reset(carry_out.core, carry_out.start)
    _, _, last_value = net.apply(params, start_core, carry_out.obs, carry_out.prev_action)
    return carry_out, traj, last_value

  def a2c(params, opt_state, core, traj: Transition, adv, ret, key):
    del key

    def loss(p):
      logits, values = net.unroll(p, core, traj.obs, traj.prev_action, traj.start)
      return ac.a2c_loss(logits, values, traj.action, adv, ret, L.value_coef, L.entropy, normalise=L.a2c_normalise)

    grads, metrics = jax.grad(loss, has_aux=True)(params)
    params, opt_state = opt.update(grads, opt_state, params)
    return params, opt_state, metrics

  def ppo(params, opt_state, core, traj: Transition, adv, ret, key):
    def minibatch(c, sub):
      params, opt_state = c

      def loss(p):
        t, a, r, sub_core = sub
        sub_core = jax.tree_util.tree_map(lambda x: x[0], sub_core)  # the core at the rollout's start
        logits, values = net.unroll(p, sub_core, t.obs, t.prev_action, t.start)
        return ac.ppo_loss(logits, values, t.action, t.log_prob, t.value, a, r, L.clip, L.value_coef, L.entropy)

      grads, metrics = jax.grad(loss, has_aux=True)(params)
      params, opt_state = opt.update(grads, opt_state, params)
      return (params, opt_state), metrics

    def epoch(c, k):
      first_core = jax.tree_util.tree_map(lambda x: x[None], core)  # (1, B, h): shuffled along with the steps
      batches = block_minibatches(k, (traj, adv, ret, first_core), B, L.minibatches, L.shuffle_blocks)
      return jax.lax.scan(minibatch, c, batches)

    (params, opt_state), metrics = jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, L.epochs))
    return params, opt_state, {k: v.mean() for k, v in metrics.items() if k != "clip_fraction"}

  learn = {"a2c": a2c, "ppo": ppo}[algo]

  def update(state: TrainState, tasks: Tasks):
    k_roll, k_learn, key = jax.random.split(state.key, 3)
    env_out, traj, last_value = rollout_(state.params, state.env, k_roll, tasks.pool)
    adv, ret = ac.gae(
      traj.reward, traj.value, traj.done, last_value, L.gamma, L.gae_lambda, traj.truncated, traj.final_value
    )
    params, opt_state, losses = learn(state.params, state.opt_state, state.env.core, traj, adv, ret, k_learn)
    params = net.learn_structure(params, traj.obs, traj.start)  # MGRL's graph grows with what it saw
    curves = {**episode_curves(traj), **{k: losses[k] for k in ("policy_loss", "value_loss", "entropy")}}
    return state._replace(params=params, opt_state=opt_state, env=env_out, key=key), curves

  def run(state: TrainState, n: int, tasks: Tasks):
    """The next `n` updates of every seed (n static)."""
    return seed_updates(lambda st: update(st, tasks), state, n, axes=AXES, in_turn=in_turn)

  return Trainer(tasks, init, run, rollout_, env, net)
