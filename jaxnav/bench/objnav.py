"""`python -m jaxnav.bench objnav`: PPO training in env steps/s, jaxnav's trainer vs brax's PPO and PyTorch on MuJoCo C.

Every side trains the objnav actor-critic task with PPO on B envs, T-step rollouts and jaxnav's PPO settings
(`Learning()`, a constant learning rate): jaxnav's trainer in jitted chunks of updates, with a feed-forward core
("ff", hidden 64) and with the objnav study's own LSTM core; the same env stepped with random actions only (what
training costs beyond the env); brax's own `ppo.train` on BraxObjectNav with a categorical head on brax's MLPs
(64, 64), and jaxnav's trainer given those very MLPs (network for network); and a PyTorch PPO in cleanrl's shape
(ppo.py, ppo_atari_lstm.py for the LSTM), a port of jaxnav's network, on MuJoCo C twins of the same tasks, one
single-threaded process per core each training its own agent.
"""

import dataclasses
import multiprocessing
import os
import platform
import statistics
import threading
import time

import brax
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.training import distribution, networks, types
from brax.training.agents.ppo import networks as ppo_networks

from jaxnav import devices as devices_lib
from jaxnav.algos.on_policy import Learning
from jaxnav.bench.timing import interleaved_rates, median_ratio
from jaxnav.bench.workers import Workers, pin
from jaxnav.mujoco_c import export_scene
from jaxnav.nn import actor_critic, layers
from jaxnav.nn.actor_critic import Network
from jaxnav.spec import SceneSpec, SpecError, load_spec
from jaxnav.tasks.objnav.config import ObjNavConfig
from jaxnav.tasks.objnav.trainer import make_env, make_trainer, state_sharding, training_tasks
from jaxnav.wrappers.autoreset import AutoReset, random_actions, task_params
from jaxnav.wrappers.autoreset import rollout as env_rollout
from jaxnav.wrappers.brax import BraxObjectNav, flat_observation

HIDDEN = 64  # every side's width: jaxnav's encoder and heads, brax's two hidden layers per network
# brax compiles its training epoch twice here (JAX_LOG_COMPILES shows it): its first call's inputs are placed unlike
# the pmapped epoch's outputs that later calls get (they come from jaxnav's device_put_replicated shim)
WARMUP_EPOCHS = 2


def bench_config(envs: int, rollout: int, pool: int, core: str = "ff") -> ObjNavConfig:
  """The trainer's config for the bench: PPO, one seed, a `core` ("ff" or the study's "lstm") of width HIDDEN."""
  cfg = ObjNavConfig()
  return dataclasses.replace(
    cfg,
    algo=("ppo",),
    seeds=1,
    envs=envs,
    rollout=rollout,
    learning=Learning(),
    network=Network(core=core, hidden=HIDDEN),
    scenes=dataclasses.replace(cfg.scenes, pool=pool),
  )


# ----------------------------------------------------------------------------------------- brax's PPO, categorical
class _OneHotCategorical:
  """softmax(logits) over the last axis with one-hot float samples. brax's PPO loss logs the mean, min and max of
  any distribution's `loc` and `scale`: here the logits and the probabilities."""

  def __init__(self, logits):
    self.logits = logits
    self.log_p = jax.nn.log_softmax(logits)
    self.loc, self.scale = logits, jnp.exp(self.log_p)

  def sample(self, seed):
    return jax.nn.one_hot(jax.random.categorical(seed, self.logits), self.logits.shape[-1])

  def mode(self):
    return jax.nn.one_hot(jnp.argmax(self.logits, -1), self.logits.shape[-1])

  def log_prob(self, x):
    return jnp.sum(x * self.log_p, -1)

  def entropy(self):
    return -jnp.sum(self.scale * self.log_p, -1)


class Categorical(distribution.ParametricDistribution):
  """A categorical action distribution for brax's PPO (brax ships continuous ones only): parameters are `size`
  logits, an action is the one-hot vector of the sampled choice (BraxObjectNav acts on its argmax)."""

  def __init__(self, size: int):
    super().__init__(
      param_size=size, postprocessor=distribution.IdentityPostprocessor(), event_ndims=0, reparametrizable=False
    )

  def create_dist(self, parameters):
    return _OneHotCategorical(parameters)

  def log_prob(self, parameters, actions):
    return self.create_dist(parameters).log_prob(actions)

  def entropy(self, parameters, seed):
    del seed  # exact, not sampled
    return self.create_dist(parameters).entropy()


def categorical_networks(
  observation_size, action_size: int, preprocess_observations_fn=types.identity_observation_preprocessor
):
  """brax's network_factory for discrete actions: policy and value MLPs (HIDDEN, HIDDEN), ReLU, and Categorical."""
  policy = networks.make_policy_network(
    action_size,
    observation_size,
    preprocess_observations_fn=preprocess_observations_fn,
    hidden_layer_sizes=(HIDDEN, HIDDEN),
  )
  value = networks.make_value_network(
    observation_size, preprocess_observations_fn=preprocess_observations_fn, hidden_layer_sizes=(HIDDEN, HIDDEN)
  )
  return ppo_networks.PPONetworks(
    policy_network=policy, value_network=value, parametric_action_distribution=Categorical(action_size)
  )


class BraxEpochs:
  """brax's ppo.train on BraxObjectNav(env) with jaxnav's PPO settings, in a thread of its own that pauses in its
  progress callback after every epoch (`updates` training steps, each one T-step unroll of every env and
  epochs × minibatches SGD steps): `epoch()` runs the next one and returns brax's own training/sps of it, so that
  brax's epochs take their turns in the same interleaved rounds as the other sides. `epochs`: how many in all."""

  def __init__(self, env, cfg: ObjNavConfig, updates: int, epochs: int):
    from brax.training.agents.ppo import train as ppo

    L, b, t = cfg.learning, cfg.envs, cfg.rollout
    self._go, self._done = threading.Semaphore(0), threading.Semaphore(0)
    self.sps, self.ends, self.error = [], [], None  # per epoch: brax's training/sps, when it ended
    self._closing = False

    def progress(step, metrics):
      self.sps.append(float(metrics["training/sps"]))
      self.ends.append(time.perf_counter())
      self._done.release()
      if not self._closing:
        self._go.acquire()  # paused until the next epoch's turn

    def train():
      try:
        self._go.acquire()
        self.start = time.perf_counter()
        # run_evals=False: no evaluator, so each progress call follows exactly one training epoch
        ppo.train(
          BraxObjectNav(env),
          num_timesteps=epochs * updates * b * t,
          num_evals=epochs + 1,
          run_evals=False,
          num_eval_envs=8,
          num_envs=b,
          episode_length=env.spec.actions["max_steps"],
          unroll_length=t,
          batch_size=b // L.minibatches,
          num_minibatches=L.minibatches,
          num_updates_per_batch=L.epochs,
          learning_rate=L.lr,
          entropy_cost=L.entropy,
          discounting=L.gamma,
          gae_lambda=L.gae_lambda,
          clipping_epsilon=L.clip,
          clipping_epsilon_value=L.clip,
          vf_loss_coefficient=L.value_coef,
          max_grad_norm=L.max_grad_norm,
          normalize_advantage=True,
          network_factory=categorical_networks,
          seed=0,
          progress_fn=progress,
        )
      except BaseException as e:  # raised again by epoch(), in the bench's thread
        self.error = e
      finally:
        self._done.release()

    self._thread = threading.Thread(target=train, daemon=True)
    self._thread.start()

  def epoch(self) -> float:
    """brax's next epoch (the first also starts the run and compiles): its training/sps."""
    self._go.release()
    self._done.acquire()
    if self.error is not None:
      raise self.error
    return self.sps[-1]

  def close(self) -> None:
    """Lets the run finish: its remaining epochs (none after the last round) without pausing."""
    self._closing = True
    self._go.release()
    self._thread.join()


# ----------------------------------------------------------------------------------------- the PyTorch peer
def _torch_setup(spec, scenes, learning, network, rollout: int, k: int, times):
  """Worker k of the PyTorch peer: one agent on its scenes, one core, one thread; an order of n trains n updates,
  then `times` holds (env stepping s, whole updates s) since the warm-up."""
  pin(k)
  import torch

  torch.set_num_threads(1)
  from jaxnav.bench.torch_ppo import PPO

  agent = PPO(spec, scenes, learning, rollout, network.hidden, network.class_dim, seed=k, core=network.core)
  agent.update()  # warm-up
  agent.env_s = agent.total_s = 0.0

  def work(updates: int):
    for _ in range(updates):
      agent.update()
    times[:] = agent.env_s, agent.total_s

  return work


def brax_mlp_net(env) -> actor_critic.ActorCritic:
  """brax's PPO networks (categorical_networks) as a jaxnav actor-critic: policy and value MLPs (HIDDEN, HIDDEN)
  with make_policy_network's default ReLU, on BraxObjectNav's flat observation; no recurrence, no previous action."""
  num_actions = env.num_actions
  policy, value = layers.mlp((HIDDEN, HIDDEN, num_actions)), layers.mlp((HIDDEN, HIDDEN, 1))  # ReLU between
  size = BraxObjectNav(env).observation_size

  def flat(obs):  # (..., per-env shapes) -> (..., size)
    lead = obs["target"].shape
    rows = jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[len(lead) :]), obs)
    return jax.vmap(lambda o: flat_observation(env, o))(rows).reshape(lead + (size,))

  def init(key):
    k_policy, k_value = jax.random.split(key)
    return {"policy": policy.init(k_policy, size), "value": value.init(k_value, size)}

  def apply(params, carry, obs, prev_action):
    x = flat(obs)
    return carry, policy.apply(params["policy"], x), value.apply(params["value"], x)[..., 0]

  def unroll(params, carry, obs, prev_action, start):
    return apply(params, carry, obs, prev_action)[1:]

  return actor_critic.ActorCritic(
    init,
    apply,
    unroll,
    initial_carry=lambda shape: (),
    reset=lambda carry, done: carry,
    with_prior=lambda params, graphs: params,
    learn_structure=lambda params, obs, start: params,
  )


def jaxnav_calls(
  cfg: ObjNavConfig,
  spec: SceneSpec,
  updates: int,
  d: int,
  env_only: bool = True,
  brax_net: bool = False,
  agent: str = "plain",
):
  """jaxnav's sides compiled and warmed up on `d` devices: ({name: call timing one chunk's worth of env steps},
  {name: compile s}, the training env, the trainer's first B tasks as host EnvParams). Every call restarts from
  the same state. `env_only`: with the env stepped alone (a second config on the same batch needs it once);
  `brax_net`: jaxnav's trainer with brax's networks (brax_mlp_net) instead of the `agent`'s."""
  n, t = updates, cfg.rollout
  cfg = dataclasses.replace(cfg, learning=dataclasses.replace(cfg.learning, shuffle_blocks=d))  # each device's own
  env = make_env(cfg.scenes, spec, cfg.scenes.train_horizon, cfg.false_done, progress=cfg.progress)
  trainer = make_trainer(cfg, spec, "ppo", env=env, agent=agent, net=brax_mlp_net(env) if brax_net else None)
  env, auto = trainer.env.env, AutoReset(trainer.env)  # the plain env (the peers get it), the stepped one
  tasks = jax.jit(lambda: training_tasks(trainer, cfg))()
  state = jax.jit(trainer.init)(jax.random.key(0), tasks)
  # env-only and the rollout profile start from the trainer's first envs (seed 0) and its parameters
  params, carry = jax.tree_util.tree_map(lambda x: x[0], (state.params, state.env))
  pinned = {}
  sharding = state_sharding(d, state)  # the training's: the env batch split, the rest replicated
  if sharding is not None:
    split = sharding.env
    whole = devices_lib.replicated(split, tasks)
    pinned = {"in_shardings": (sharding, whole), "out_shardings": (sharding, None)}
    state, tasks = jax.device_put((state, tasks), (sharding, whole))
    carry = jax.device_put(carry, devices_lib.agent_sharding(d, carry))
    params = jax.device_put(params, devices_lib.replicated(split, params))
  obs, vstate = carry.obs, carry.vstate

  # ---------------- jaxnav: n PPO updates (rollout, GAE, epochs × minibatches) in one jitted chunk
  t0 = time.perf_counter()
  chunk = jax.jit(lambda s, k: trainer.run(s, n, k), **pinned).lower(state, tasks).compile()
  compile_s = time.perf_counter() - t0
  jax.block_until_ready(chunk(state, tasks))  # warm-up

  # ---------------- env only: the same envs, n·T auto-resetting steps of uniform actions (the first policy is
  # near-uniform over all actions, so as many episodes end by Done), scanned in one jitted call
  scan = jax.jit(lambda o, v, pool, k: env_rollout(auto, k, o, v, pool, n * t, random_actions(env.num_actions)))
  t0 = time.perf_counter()
  scan = scan.lower(obs, vstate, tasks.pool, jax.random.key(1)).compile() if env_only else None
  env_compile_s = time.perf_counter() - t0
  if env_only:
    jax.block_until_ready(scan(obs, vstate, tasks.pool, jax.random.key(1)))

  # ---------------- profile: the trainer's own rollouts alone (policy forward, sampling, env step, SPL bookkeeping,
  # the kept trajectory), n of them as in a chunk, so that a chunk's time splits into rollout and update
  def rollouts(params, carry, tasks, key):
    def body(c, k):
      c, _, last_value = trainer.rollout(params, c, k, tasks.pool)
      return c, last_value

    return jax.lax.scan(body, carry, jax.random.split(key, n))

  t0 = time.perf_counter()
  roll = jax.jit(rollouts).lower(params, carry, tasks, jax.random.key(2)).compile()
  roll_compile_s = time.perf_counter() - t0
  jax.block_until_ready(roll(params, carry, tasks, jax.random.key(2)))

  host = jax.tree_util.tree_map(np.asarray, task_params(tasks.pool, np.asarray(state.env.vstate.task[0])))
  calls = {
    "jaxnav": lambda: jax.block_until_ready(chunk(state, tasks)),
    "env_only": lambda: jax.block_until_ready(scan(obs, vstate, tasks.pool, jax.random.key(3))),
    "jaxnav_rollout": lambda: jax.block_until_ready(roll(params, carry, tasks, jax.random.key(4))),
  }
  compiled = {"jaxnav": compile_s, "env_only": env_compile_s, "jaxnav_rollout": roll_compile_s}
  if not env_only:
    del calls["env_only"], compiled["env_only"]
  return calls, compiled, env, host


def run(args) -> dict:
  spec = load_spec(args.spec)
  b, t, n, d, p, rounds = args.batch, args.rollout, args.updates, args.devices, args.torch_processes, args.rounds
  cfg = bench_config(b, t, args.pool)
  m = cfg.learning.minibatches
  # bad sizes are SpecErrors: __main__ exits 2 with the one line
  try:
    import torch
  except ImportError:
    raise SpecError("objnav's PyTorch side needs torch (pip install torch, the bench extra)") from None
  try:
    devices_lib.check(d, b)
  except ValueError as e:
    raise SpecError(str(e)) from None
  if b % p:
    raise SpecError(f"--batch {b} does not split evenly over {p} --torch-processes")
  for parts, what in (
    (1, "the batch"),
    (d, "each device's share (brax splits minibatches per device)"),
    (p, "each torch process's share"),
  ):
    if (b // parts) % m:
      raise SpecError(f"{what} of --batch {b} ({b // parts} envs) does not split into {m} PPO minibatches")

  calls, compiled, env, host = jaxnav_calls(cfg, spec, n, d)
  # the study's own core (the default objnav config's LSTM) on the same batch and devices
  lstm = bench_config(b, t, args.pool, "lstm")
  lstm_calls, lstm_compiled, _, _ = jaxnav_calls(lstm, spec, n, d, env_only=False)
  calls.update({f"{k}_lstm": call for k, call in lstm_calls.items()})
  compiled.update({f"{k}_lstm": c for k, c in lstm_compiled.items()})
  # network for network against brax: jaxnav's trainer given brax's two MLPs on brax's flat observation
  same_calls, same_compiled, _, _ = jaxnav_calls(cfg, spec, n, d, env_only=False, brax_net=True)
  calls["jaxnav_brax_net"], compiled["jaxnav_brax_net"] = same_calls["jaxnav"], same_compiled["jaxnav"]

  # ---------------- PyTorch on MuJoCo C: the trainer's first tasks exported, split over the processes; one pool
  # of workers per core type (each worker one agent)
  scenes = [export_scene(env.spec, host, i) for i in range(b)]
  share = b // p
  ctx = multiprocessing.get_context("spawn")  # as Workers': shared memory handed over at the workers' spawn
  times = {core: [ctx.RawArray("d", 2) for _ in range(p)] for core in ("ff", "lstm")}

  def workers(c: ObjNavConfig):
    core = c.network.core
    return Workers(
      _torch_setup,
      [(env.spec, scenes[k * share : (k + 1) * share], c.learning, c.network, t, k, times[core][k]) for k in range(p)],
    )

  # ---------------- brax's PPO: its warm-up (compiling) epochs now, then one epoch in each round
  brax_side = BraxEpochs(env, cfg, n, WARMUP_EPOCHS + rounds)
  for _ in range(WARMUP_EPOCHS):
    brax_side.epoch()

  work, torch_work = n * b * t, args.torch_updates * b * t
  try:
    with workers(cfg) as ff_workers, workers(lstm) as lstm_workers:
      rates = interleaved_rates(
        [(name, call, work) for name, call in calls.items()]
        + [
          ("brax", brax_side.epoch, work),
          ("torch", lambda: ff_workers.run(args.torch_updates), torch_work),
          ("torch_lstm", lambda: lstm_workers.run(args.torch_updates), torch_work),
        ],
        rounds,
      )
  finally:
    brax_side.close()
  env_s, torch_total_s = (sum(x[i] for x in times["ff"]) for i in (0, 1))
  lstm_env_s, lstm_total_s = (sum(x[i] for x in times["lstm"]) for i in (0, 1))
  brax_own = brax_side.sps[WARMUP_EPOCHS:]  # brax's own training/sps of its timed epochs
  brax_warmup_s = sum(work / sps for sps in brax_side.sps[:WARMUP_EPOCHS])

  med = {k: statistics.median(v) for k, v in rates.items()}
  seconds = lambda name: work / med[name]  # noqa: E731 - a chunk's worth of steps, at that side's median rate
  return {
    "benchmark": "objnav",
    "jaxnav_steps_per_s": round(med["jaxnav"]),
    "env_only_steps_per_s": round(med["env_only"]),
    "train_over_env": round(median_ratio(rates["jaxnav"], rates["env_only"]), 3),
    "brax_ppo_steps_per_s": round(med["brax"]),
    "torch_steps_per_s": round(med["torch"]),
    "ratio_brax": round(median_ratio(rates["jaxnav"], rates["brax"]), 3),
    "jaxnav_brax_net_steps_per_s": round(med["jaxnav_brax_net"]),
    "ratio_brax_same_net": round(median_ratio(rates["jaxnav_brax_net"], rates["brax"]), 3),
    "ratio_torch": round(median_ratio(rates["jaxnav"], rates["torch"]), 3),
    "jaxnav_lstm_steps_per_s": round(med["jaxnav_lstm"]),
    "train_over_env_lstm": round(median_ratio(rates["jaxnav_lstm"], rates["env_only"]), 3),
    "torch_lstm_steps_per_s": round(med["torch_lstm"]),
    "ratio_torch_lstm": round(median_ratio(rates["jaxnav_lstm"], rates["torch_lstm"]), 3),
    "jaxnav_lstm_compile_s": round(compiled["jaxnav_lstm"], 2),
    "jaxnav_compile_s": round(compiled["jaxnav"], 2),
    "env_only_compile_s": round(compiled["env_only"], 2),
    "jaxnav_rollout_compile_s": round(compiled["jaxnav_rollout"], 2),
    "brax_compile_s": round(brax_warmup_s - WARMUP_EPOCHS * work / statistics.median(brax_own), 2),
    "brax_first_epoch_done_s": round(brax_side.ends[0] - brax_side.start, 2),
    "profile": {
      "jaxnav_chunk_s": round(seconds("jaxnav"), 3),
      "jaxnav_rollout_s": round(seconds("jaxnav_rollout"), 3),
      "jaxnav_update_s": round(seconds("jaxnav") - seconds("jaxnav_rollout"), 3),
      "jaxnav_env_s": round(seconds("env_only"), 3),
      "jaxnav_rollout_fraction": round(med["jaxnav"] / med["jaxnav_rollout"], 3),
      "torch_env_fraction": round(env_s / torch_total_s, 3),
      "torch_compute_fraction": round(1 - env_s / torch_total_s, 3),
      "jaxnav_lstm_chunk_s": round(seconds("jaxnav_lstm"), 3),
      "jaxnav_lstm_rollout_s": round(seconds("jaxnav_rollout_lstm"), 3),
      "jaxnav_lstm_update_s": round(seconds("jaxnav_lstm") - seconds("jaxnav_rollout_lstm"), 3),
      "torch_lstm_env_fraction": round(lstm_env_s / lstm_total_s, 3),
    },
    "unit": "env steps per second (each env step = %d physics steps + one %d-ray semantic scan)"
    % (spec.physics["substeps"], spec.sensor["rays"]),
    "batch": b,
    "rollout": t,
    "updates": n,
    "torch_updates": args.torch_updates,
    "torch_processes": p,
    "devices": d,
    "pool": args.pool,
    "rounds": rounds,
    "ppo": {
      "epochs": cfg.learning.epochs,
      "minibatches": m,
      "hidden": HIDDEN,
      "episode_steps": env.spec.actions["max_steps"],
    },
    "sides": {
      "jaxnav": "make_trainer(cfg, spec, 'ppo').run: `updates` PPO updates in one jitted chunk (core ff)",
      "jaxnav_lstm": "the same with the objnav study's LSTM core (the default ObjNavConfig's network, hidden 64)",
      "jaxnav_brax_net": "the same trainer with brax's networks (bench.objnav.brax_mlp_net: policy and value MLPs "
      "(64, 64), ReLU, on BraxObjectNav's flat observation): ratio_brax_same_net races trainer for trainer",
      "env_only": "the trainer's env and envs, uniform random actions, autoreset.rollout scanned in one call",
      "brax": "brax.training.agents.ppo.train on BraxObjectNav(trainer.env), Categorical head, MLPs (64, 64)",
      "torch": "cleanrl-shaped PPO, a port of jaxnav's network, on MuJoCo C twins of the trainer's tasks; one "
      "single-threaded process per core, each its own agent on batch/processes envs",
      "torch_lstm": "the same port with an nn.LSTMCell core, replayed as cleanrl's ppo_atari_lstm.py does (the "
      "encoder and heads batched over a minibatch's sequences, the cell step by step)",
    },
    "statistic": "median over interleaved rounds; ratios: median of the rounds' ratios",
    "notes": [
      f"brax's ppo.train runs in a thread of its own, paused in its progress callback after each epoch: after "
      f"{WARMUP_EPOCHS} warm-up (compiling) epochs, one epoch of `updates` training steps is its turn in each "
      "interleaved round, timed as every side's call is (brax_own_sps: brax's own training/sps of those epochs)",
      "brax_compile_s: its warm-up epochs' time beyond as many steady epochs'; brax_first_epoch_done_s: from "
      "the run's start to the end of its first epoch (env reset and init included)",
      "brax's AutoResetWrapper restarts each env in the house it reset to; jaxnav draws a pool task per "
      "episode; the MuJoCo C envs restart in their own scene",
      "torch rate: the processes' summed env steps over the wall time of the slowest; torch fractions: "
      "the workers' own timers (env: transition + observe/restart; compute: the rest of update())",
      "jaxnav_rollout_s: the trainer's own rollouts (Trainer.rollout, `updates` of them scanned) without the "
      "updates; jaxnav_update_s = chunk − rollout (GAE + PPO epochs)",
    ],
    "rates": {k: [round(r) for r in v] for k, v in rates.items()},
    "brax_own_sps": [round(r) for r in brax_own],
    "versions": {
      "jax": jax.__version__,
      "brax": brax.__version__,
      "torch": torch.__version__,
      "mujoco": mujoco.__version__,
      "python": platform.python_version(),
    },
    "machine": f"{platform.machine()}, {os.cpu_count()} cores",
  }
