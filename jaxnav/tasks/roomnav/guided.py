"""Guided RoomNav episodes in the MJX houses: a high-level policy proposes a sub-target room type, the sub-policy runs
toward it for at most N steps (or until it arrives), the room bits seen meanwhile are observed, and the loop plans
again (BRM §4.2). The high level is one of POLICIES; all of them run in one compiled program (the policy and N are
arrays), vmapped over episodes."""

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.envs.roomnav import RoomNav, room_distance
from jaxnav.nn.layers import dense, lstm
from jaxnav.tasks.roomnav import brm

POLICIES = ("random", "pure_subpolicy", "brm", "lstm_controller")
RANDOM, PURE, BRM, LSTM = range(len(POLICIES))


class ControllerNet(NamedTuple):
  """BRM's RNN controller: an LSTM over x = (s_s, B, last sub-task one-hot, target one-hot) (4K inputs), a policy
  over the K sub-tasks and a value. init(key) -> params; apply(params, carry, x) -> (carry, logits (K,), value)."""

  init: Callable
  apply: Callable
  hidden: int


def controller_net(K: int, hidden: int = 50) -> ControllerNet:
  cell, policy, value = lstm(hidden), dense(K), dense(1)

  def init(key):
    k_cell, k_pi, k_v = jax.random.split(key, 3)
    p = {"cell": cell.init(k_cell, 4 * K), "policy": policy.init(k_pi, hidden), "value": value.init(k_v, hidden)}
    p["policy"]["w"] = p["policy"]["w"] * 0.01
    return p

  def apply(params, carry, x):
    carry = cell.apply(params["cell"], carry, x)
    return carry, policy.apply(params["policy"], carry[0]), value.apply(params["value"], carry[0])[..., 0]

  return ControllerNet(init, apply, hidden)


def parameter_count(tree) -> int:
  return int(sum(x.size for x in jax.tree_util.tree_leaves(tree)))


class Guide(NamedTuple):
  """The high level's state in one episode."""

  sub: jax.Array  # () int32 the sub-target room type
  seg_t: jax.Array  # () int32 steps since the last decision
  bits: jax.Array  # (K,) bool room bits OR-ed since the last decision (B)
  counts: brm.Counts  # BRM's observations so far
  core: tuple  # the LSTM controller's (h, c)
  decisions: jax.Array  # () int32 sub-tasks proposed


class Step(NamedTuple):
  """What one env step records (leaves (H, E, ...) after the scan); the controller's A2C replays it."""

  alive: jax.Array  # bool: the episode was running at this step
  decided: jax.Array  # bool: a sub-task was proposed before this step's action
  x: jax.Array  # (4K,) the controller's input at a decision
  sub: jax.Array  # int32 the sub-target in force
  pose: jax.Array  # (2,) after the step
  success: jax.Array  # bool: the target room was reached at this step


class Outcome(NamedTuple):
  """Per episode: reached (bool), the step it was reached at (H + 1 if never), sub-tasks proposed, and the final
  posterior's log-probabilities (K, K)."""

  success: jax.Array
  steps: jax.Array
  decisions: jax.Array
  log_posterior: jax.Array


CHUNK = 50  # env steps per scanned chunk: play stops after the chunk in which the last episode ended


class Guided(NamedTuple):
  """The guided episodes' carry (E episodes): the envs, the guide, the sub-policy's core and last action, who is
  still running, who needs a new sub-target, and the step each reached its target at (horizon + 1: not yet)."""

  obs: dict
  state: object
  guide: Guide
  core: object
  prev: jax.Array
  alive: jax.Array
  need: jax.Array
  reached_at: jax.Array


def make_play(env: RoomNav, net, controller: ControllerNet):
  """play(sub_params, ctrl_params, model, tasks (E,), key, policy, N) -> (Outcome (E,), Step (H, E)): each task
  played once from its spawn, up to the env's horizon H, by POLICIES[policy] with exploration steps N (both
  arrays, so every policy runs the same program); one sub-policy and controller (vmap over their parameters for
  several seeds). Actions are sampled, at both levels, as they were trained."""
  K = env.spec.num_rooms
  horizon = env.spec.actions["max_steps"]
  chunks = -(-horizon // CHUNK)
  A = env.num_actions

  def decide(ctrl_params, model, guide: Guide, room, target, policy, key):
    """A new sub-target for one episode: (Guide, controller input x)."""
    first = guide.decisions == 0
    counts = jax.tree_util.tree_map(
      lambda new, old: jnp.where(first, old, new), brm.observe(guide.counts, guide.bits), guide.counts
    )
    planned, _ = brm.plan(brm.log_posterior(model, counts), room, target)
    last = jnp.where(first, jnp.zeros(K), jax.nn.one_hot(guide.sub, K))
    x = jnp.concatenate([room.astype(jnp.float32), guide.bits.astype(jnp.float32), last, jax.nn.one_hot(target, K)])
    core, logits, _ = controller.apply(ctrl_params, guide.core, x)
    proposed = jax.random.categorical(key, logits).astype(jnp.int32)
    sub = jnp.select([policy == BRM, policy == LSTM], [planned, proposed], target)
    return Guide(sub, jnp.int32(0), room, counts, core, guide.decisions + 1), x

  def play(sub_params, ctrl_params, model: brm.Model, tasks, key, policy, N):
    n = tasks.target.shape[0]
    obs, state = jax.vmap(env.reset)(jax.random.split(key, n), tasks)
    zeros = jnp.zeros((n, controller.hidden))
    guide = Guide(
      tasks.target,
      jnp.zeros(n, jnp.int32),
      obs["room"],
      jax.vmap(lambda _: brm.no_counts(K))(tasks.target),
      (zeros, zeros),
      jnp.zeros(n, jnp.int32),
    )
    c0 = Guided(
      obs,
      state,
      guide,
      net.initial_carry((n,)),
      jnp.full(n, A),
      jnp.ones(n, bool),
      jnp.ones(n, bool),
      jnp.full(n, horizon + 1, jnp.int32),
    )

    def step(c: Guided, k):
      obs, state, guide, core, prev, alive, need, reached_at = c
      k_dec, k_act = jax.random.split(k)
      new, x = jax.vmap(decide, (None, None, 0, 0, 0, None, 0))(
        ctrl_params, model, guide, obs["room"], tasks.target, policy, jax.random.split(k_dec, n)
      )
      decided = need & alive
      guide = jax.tree_util.tree_map(
        lambda a, b: jnp.where(decided.reshape(decided.shape + (1,) * (a.ndim - 1)), a, b), new, guide
      )
      core = net.reset(core, decided)
      prev = jnp.where(decided, A, prev)
      core, logits, _ = net.apply(sub_params, core, {**obs, "target": guide.sub}, prev)
      logits = jnp.where(policy == RANDOM, 0.0, logits)
      action = jax.random.categorical(k_act, logits)
      obs, state, _, done, info = jax.vmap(env.step)(jax.random.split(k_act, n), state, action, tasks)
      seg_t = guide.seg_t + 1
      guide = guide._replace(seg_t=seg_t, bits=guide.bits | obs["room"])
      arrived = jnp.take_along_axis(obs["room"], guide.sub[:, None], 1)[:, 0]
      success = alive & info["success"]
      reached_at = jnp.where(success, info["steps"], reached_at)
      record = Step(alive, decided, x, guide.sub, info["pose"][:, :2], success)
      return Guided(obs, state, guide, core, action, alive & ~done, (seg_t >= N) | arrived, reached_at), record

    like = jax.eval_shape(lambda: jax.lax.scan(step, c0, jax.random.split(key, CHUNK))[1])
    buffer = jax.tree_util.tree_map(lambda s: jnp.zeros((chunks * CHUNK,) + s.shape[1:], s.dtype), like)

    def chunk(carry):
      i, c, buffer = carry
      c, rec = jax.lax.scan(step, c, jax.random.split(jax.random.fold_in(key, i), CHUNK))
      buffer = jax.tree_util.tree_map(lambda b, r: jax.lax.dynamic_update_slice_in_dim(b, r, i * CHUNK, 0), buffer, rec)
      return i + 1, c, buffer

    def going(carry):
      i, c, _ = carry
      return (i < chunks) & c.alive.any()

    _, c, steps = jax.lax.while_loop(going, chunk, (0, c0, buffer))
    steps = jax.tree_util.tree_map(lambda b: b[:horizon], steps)
    post = jax.vmap(lambda g: brm.log_posterior(model, brm.observe(g.counts, g.bits)))(c.guide)
    return Outcome(c.reached_at <= horizon, c.reached_at, c.guide.decisions, post), steps

  return play


def spawn_metres(spec, tasks):
  """(E,) geodesic metres from each task's spawn to its nearest target room (the x-axis of BRM's Figs. 2 and 4)."""
  return jax.vmap(lambda p: room_distance(spec, p.layout, p.target, p.layout.spawn[:2]))(tasks)
