"""SAVN (Wortsman et al. 2019) in the MJX houses: episodes that adapt their own copy of the navigator while they
run, and the meta-training of its start θ₀ and of the learned interaction loss φ.

An episode of H steps runs `adaptations` segments of `adapt_every` steps; after each one it is still alive, it takes
one SGD step θ ← θ − α ∇_θ L_φ(θ; the segment), L_φ the learned loss of the segment's LSTM hidden states ⊕ action
probabilities (no reward: it also runs at test time); the rest of the episode runs with the last θ. The episodes of a
batch are one `jax.vmap`, so each carries its own adapted parameters inside one XLA program. The meta-objective is
the A2C loss of the whole episode (GAE γ, τ; no bootstrap past its end), differentiated back to θ₀ and φ through the
inner steps (second order unless `first_order`), by replaying the recorded episode: its observations and actions
are constants, the network and the adaptations are recomputed under the gradient. An episode without adaptations
(`adaptations` 0) is plain episodic A2C, the baselines of distil-adapt's Table 1.
"""

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav import optim
from jaxnav.algos import a2c_ppo as ac
from jaxnav.algos import maml
from jaxnav.envs.objnav import DONE, ObjectNav
from jaxnav.fit import SEED_AXES, LearnerState, seed_updates
from jaxnav.nn.learned_loss import learned_loss
from jaxnav.tasks.objnav.config import SavnConfig
from jaxnav.tasks.objnav.evaluate import Episodes, end_distance
from jaxnav.wrappers.autoreset import Pool, task_params
from jaxnav.wrappers.episode import spl as episode_spl


class Adaptation(NamedTuple):
  """How an episode adapts: every `every` steps, at most `times` SGD steps of size `lr`."""

  every: int = 6  # SAVN and distil-adapt: a gradient every six steps
  times: int = 4  # at most four (distil-adapt Table 5: more hurts)
  lr: float = 0.01  # distil-adapt's α
  first_order: bool = False  # SAVN differentiates through the inner gradient (create_graph=True)


class Step(NamedTuple):
  """One env step of an episode ((H,) leaves per episode; obs (H, ...)): what the replay and the scores need."""

  obs: dict
  prev_action: jax.Array  # int32, num_actions at the first step
  action: jax.Array
  reward: jax.Array
  alive: jax.Array  # bool: the episode was running before this step
  done: jax.Array  # bool: it ended at this step
  success: jax.Array  # bool: it ended here with the target in view
  pose: jax.Array  # (2,) where the robot stood before the step
  here: jax.Array  # (2,) where it stands after


def adaptation(cfg: SavnConfig, adapts: bool) -> Adaptation:
  """SAVN's adaptation of a run of `cfg`: its inner steps, or none for a run that does not adapt."""
  return Adaptation(cfg.adapt_every, cfg.adaptations if adapts else 0, cfg.inner_lr, cfg.first_order)


def any_alive(alive, pooled: tuple = ()) -> jax.Array:
  """() bool: some episode of the batch is alive, pooled over the vmapped axes named in `pooled` (under a vmap a
  batched condition would run both branches of a `lax.cond`; pooled, the skip of a dead segment survives it)."""
  live = jnp.any(alive).astype(jnp.int32)
  for name in pooled:
    live = jax.lax.psum(live, name)
  return live > 0


def run_steps(net, theta, core, obs, prev):
  """The network over n recorded steps of one episode from recurrent state `core` (no resets; `net.unroll`: the
  encoder and the heads once over the n steps, only the recurrence stepped): (core, logits (n, A), values (n,),
  the learned loss's input (n, hidden + A))."""
  logits, values, hidden, core = net.unroll(theta, core, obs, prev, jnp.zeros(prev.shape, bool), states=True)
  return core, logits, values, jnp.concatenate([hidden, jax.nn.softmax(logits)], -1)


def segment_loss(net, every: int, phi, theta, batch):
  """maml's loss(θ, batch) for one segment of `every` steps: L_φ of the segment replayed with θ from its start;
  metrics keep the replay's outputs (so a segment is computed once for both)."""
  core, seg = batch
  core, logits, values, features = run_steps(net, theta, core, seg.obs, seg.prev_action)
  return learned_loss(every).apply(phi, features), {"core": core, "logits": logits, "values": values}


def adapt(net, adaptation: Adaptation, theta, phi, core, seg: Step, alive):
  """One episode's inner step on a finished segment; an episode that has ended keeps its θ (lr 0)."""
  loss = partial(segment_loss, net, adaptation.every, phi)
  return maml.sgd_step(loss, theta, adaptation.lr * alive, (core, seg), first_order=adaptation.first_order)


def segments(adaptation: Adaptation, horizon: int) -> int:
  """Segments of an episode of `horizon` steps (the last one may run past it)."""
  k, times = adaptation.every, adaptation.times
  if horizon < k * times:
    raise ValueError(f"an episode of {horizon} steps is shorter than {times} adaptations every {k} steps")
  return -(-horizon // k)


def per_episode(theta, n: int):
  """θ (...) broadcast to n episodes' copies (n, ...)."""
  return jax.tree_util.tree_map(lambda p: jnp.broadcast_to(p, (n,) + p.shape), theta)


def adapt_going(net, adaptation: Adaptation, theta, phi, core, seg: Step, going, buffer: int, pooled=()):
  """The inner step of the B episodes still running after a segment (going (B,) bool) on their own θ (B, ...).
  The running episodes are gathered into `buffer` slots and only they compute the step; more of them than slots
  (in any seed pooled over `pooled`), the whole batch computes it, those that ended with lr 0; none running, no
  step. All three give each episode the same θ."""
  n = going.shape[0]
  step = jax.vmap(lambda *a: adapt(net, adaptation, *a)[0], (0, None, 0, 0, 0))

  def full(th):
    return step(th, phi, core, seg, going)

  if buffer >= n:
    return full(theta)

  def compact(th):
    idx = jnp.nonzero(going, size=buffer, fill_value=n)[0]  # empty slots point past the batch: dropped below
    pick = lambda x: jnp.take(x, idx, 0, mode="clip")  # noqa: E731
    mine, core_s, seg_s = (jax.tree_util.tree_map(pick, x) for x in (th, core, seg))
    new = step(mine, phi, core_s, seg_s, idx < n)
    return jax.tree_util.tree_map(lambda b, x: b.at[idx].set(x, mode="drop"), th, new)

  def some(th):
    return jax.lax.cond(any_alive(jnp.sum(going) > buffer, pooled), full, compact, th)

  return jax.lax.cond(any_alive(going, pooled), some, lambda th: th, theta)


class Going(NamedTuple):
  """play's carry of B episodes: the envs, the network's core and last action, who is still running and where."""

  obs: dict
  state: object
  core: object
  prev: jax.Array  # (B,) the last action (num_actions before the first)
  alive: jax.Array  # (B,) bool
  position: jax.Array  # (B, 2) where the robot stands


def play(
  env: ObjectNav,
  net,
  adaptation: Adaptation,
  theta,
  phi,
  tasks,
  obs,
  state,
  key,
  mode,
  horizon: int,
  pooled=(),
  buffer: int | None = None,
):
  """A batch of B episodes (tasks, obs, state: (B, ...) leaves; mode an index into evaluate.MODES) from θ₀ and φ:
  (Step (B, H'), θ (B, ...) each episode's last, or θ₀ itself without adaptations), H' the horizon rounded up to
  whole segments, the steps past it dead. Episodes run in segments of `every` steps, all with the one θ₀ until
  their first inner step (a matrix product for the batch, not one matrix-vector product per episode); a segment no
  episode of the batch is alive in is skipped (a `lax.cond` on the whole batch, pooled over `pooled`: see
  any_alive), so a batch costs what its longest episode needs, not the horizon. The inner steps are computed for the
  running episodes only, gathered into `buffer` slots (default B // 2; adapt_going)."""
  k, times, num_actions = adaptation.every, adaptation.times, env.num_actions
  n = jax.tree_util.tree_leaves(obs)[0].shape[0]
  buffer = max(1, n // 2) if buffer is None else buffer

  def forward(own, c, j):
    """The network's step for the batch: θ₀ for all (one matrix product) in the first segment, before anybody
    adapts, each episode's own θ after."""
    shared = lambda: jax.vmap(net.apply, (None, 0, 0, 0))(theta, c.core, c.obs, c.prev)  # noqa: E731
    if not times:
      return shared()
    return jax.lax.cond(j == 0, shared, lambda: jax.vmap(net.apply)(own, c.core, c.obs, c.prev))

  def act_one(c: Going, key, task, core, logits):
    k_act, k_env = jax.random.split(key)
    logits = jnp.where(mode == 2, 0.0, logits)  # random: uniform
    action = jnp.where(mode == 0, jnp.argmax(logits, -1), jax.random.categorical(k_act, logits))
    obs, state, reward, done, info = env.step(k_env, c.state, action, task)
    here, alive = info["pose"][:2], c.alive
    out = Step(c.obs, c.prev, action, reward, alive, alive & done, alive & info["success"], c.position, here)
    return Going(obs, state, core, action, alive & ~done, here), out

  def live(c, key, j):
    env_c, own = c

    def step(e, kk):
      core, logits, _ = forward(own, e, j)
      return jax.vmap(act_one)(e, jax.random.split(kk, n), tasks, core, logits)

    after, seg = jax.lax.scan(step, env_c, jax.random.split(key, k))
    seg = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), seg)  # (B, k, ...)
    if times:
      own = jax.lax.cond(
        j < times,
        lambda th: adapt_going(net, adaptation, th, phi, env_c.core, seg, after.alive, buffer, pooled),
        lambda th: th,
        own,
      )
    return (after, own), seg

  def dead(c):
    """A segment of an all-ended batch: zeros of live's (B, k, ...) segment, built from the carry's leaves (not
    by tracing live once more, which would trace the env step twice)."""
    g, _ = c
    zeros = lambda x, dtype=None: jnp.zeros((n, k) + x.shape[1:], dtype or x.dtype)  # noqa: E731
    obs_z = jax.tree_util.tree_map(zeros, g.obs)
    flags, at = zeros(g.alive), zeros(g.position)
    return c, Step(obs_z, zeros(g.prev), zeros(g.prev), zeros(g.alive, jnp.float32), flags, flags, flags, at, at)

  def segment(c, x):
    key, j = x
    going, _ = c
    return jax.lax.cond(any_alive(going.alive, pooled), lambda c: live(c, key, j), dead, c)

  start = Going(
    obs, state, net.initial_carry((n,)), jnp.full(n, num_actions), jnp.ones(n, bool), tasks.layout.spawn[:, :2]
  )
  m = segments(adaptation, horizon)
  own = per_episode(theta, n) if times else ()
  (_, own), segs = jax.lax.scan(segment, (start, own), (jax.random.split(key, m), jnp.arange(m)))
  segs = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1).reshape((n, m * k) + x.shape[3:]), segs)
  return segs, own if times else theta


def replay(net, adaptation: Adaptation, theta, phi, steps: Step, pooled=()):
  """The recorded episodes' network outputs (logits (B, H', A), values (B, H')) as a differentiable function of θ₀
  and φ: the observations and actions are constants, the network and the adaptations recomputed. The adapting
  segments one by one (one no episode is alive in skipped), then the rest of the episodes in one unroll with each
  episode's last θ (skipped if every episode ended before it: at the study's episode lengths one unroll of the
  rest beats segments skipped one by one); without adaptations the whole episodes in one unroll."""
  k, times = adaptation.every, adaptation.times
  n, length = steps.action.shape
  core = net.initial_carry((n,))
  if not times:
    _, logits, values, _ = jax.vmap(partial(run_steps, net), (None, 0, 0, 0))(theta, core, steps.obs, steps.prev_action)
    return logits, values
  m = length // k
  segs = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x.reshape((n, m, k) + x.shape[2:]), 0, 1), steps)
  going = segs.alive[:, :, -1] & ~segs.done[:, :, -1]  # (m, B): still running after the segment: it adapts
  blank = lambda like: jax.tree_util.tree_map(lambda b: jnp.zeros(b.shape, b.dtype), like)  # noqa: E731

  def inner(c, x):  # an adapting segment; skipped once every episode has ended
    seg, go = x

    def live(c):
      theta, core = c
      theta, out = jax.vmap(partial(adapt, net, adaptation), (0, None, 0, 0, 0))(theta, phi, core, seg, go)
      return (theta, out["core"]), (out["logits"], out["values"])

    like = jax.eval_shape(live, c)[1]
    return jax.lax.cond(any_alive(seg.alive, pooled), live, lambda c: (c, blank(like)), c)

  theta = per_episode(theta, n)
  first = jax.tree_util.tree_map(lambda x: x[:times], (segs, going))
  (theta, core), adapting = jax.lax.scan(inner, (theta, core), first)

  def rest(core):  # past the last inner step, in one piece: each episode's last θ
    tail = jax.tree_util.tree_map(lambda x: x[:, times * k :], steps)
    _, logits, values, _ = jax.vmap(partial(run_steps, net))(theta, core, tail.obs, tail.prev_action)
    return jax.tree_util.tree_map(
      lambda x: jnp.swapaxes(x.reshape((n, m - times, k) + x.shape[2:]), 0, 1), (logits, values)
    )

  logits, values = adapting  # (m, B, k, ...)
  if m > times:
    like = jax.eval_shape(rest, core)
    tail = jax.lax.cond(any_alive(segs.alive[times:], pooled), rest, lambda c: blank(like), core)
    logits, values = (jnp.concatenate([adapting[i], tail[i]]) for i in range(2))
  return (
    jnp.swapaxes(logits, 0, 1).reshape((n, length, logits.shape[-1])),
    jnp.swapaxes(values, 0, 1).reshape((n, length)),
  )


def episodes_of(steps: Step, env: ObjectNav | None = None, tasks=None) -> Episodes:
  """evaluate.Episodes of E played episodes (steps: (E, H) leaves) for the objnav scores and plots; with the env
  and the tasks (E,), also each episode's distance to success at the end."""
  alive = steps.alive
  done_step = alive & (steps.action == DONE)
  called = done_step.any(1)
  done_at = jnp.where(called[:, None], steps.pose[jnp.arange(alive.shape[0]), jnp.argmax(done_step, 1)], jnp.nan)
  metres = jnp.sum(jnp.where(alive, jnp.linalg.norm(steps.here - steps.pose, axis=-1), 0.0), 1)
  path = jnp.where(alive[..., None], steps.here, jnp.nan).swapaxes(0, 1)
  to_success = None
  if env is not None:
    final = steps.here[jnp.arange(alive.shape[0]), jnp.maximum(alive.sum(1) - 1, 0)]  # (E, 2) after the last step
    to_success = end_distance(env, tasks, final)
  return Episodes(steps.success.any(1), alive.sum(1).astype(jnp.int32), metres, done_at, path, to_success)


def spl(played: Episodes, optimal) -> jax.Array:
  """(E,) success weighted by optimal / max(optimal, driven) metres (evaluate.spl, in the program)."""
  return episode_spl(played.success, optimal, played.metres)


def make_play(env: ObjectNav, net, adaptation: Adaptation):
  """jit(play_all(params (S, ...) {"net", "loss"}, tasks (E,), keys (S,), mode)) -> Episodes (S, ...): every seed
  plays each task once from its spawn for the env's horizon, adapting as it goes (evaluate.make_play's shape), with
  each episode's inner steps and whether adaptation changed a greedy action (changed_actions)."""
  horizon = env.spec.actions["max_steps"]

  def play_all(params, tasks, keys, mode):
    n = jax.tree_util.tree_leaves(tasks)[0].shape[0]

    def seed(p, key):
      k_reset, k_play = jax.random.split(key)
      obs, state = jax.vmap(env.reset)(jax.random.split(k_reset, n), tasks)
      steps, _ = play(env, net, adaptation, p["net"], p["loss"], tasks, obs, state, k_play, mode, horizon, ("seeds",))
      played = episodes_of(steps, env, tasks)
      if not adaptation.times:
        return played
      changed = changed_actions(net, adaptation, p["net"], p["loss"], steps, ("seeds",))
      return played._replace(inner_steps=adapted_steps(steps, adaptation), changed=changed)

    return jax.vmap(seed, axis_name="seeds")(params, keys)

  return jax.jit(play_all)


def adapted_steps(steps: Step, adaptation: Adaptation) -> jax.Array:
  """(B,) int32: the inner steps each episode (steps: (B, H) leaves) took, one per segment it outlived."""
  if not adaptation.times:
    return jnp.zeros(steps.alive.shape[0], jnp.int32)
  ends = jnp.arange(1, adaptation.times + 1) * adaptation.every - 1
  return jnp.sum(steps.alive[:, ends] & ~steps.done[:, ends], 1)


def inner_steps(steps: Step, adaptation: Adaptation) -> jax.Array:
  """() the mean number of inner steps the episodes (steps: (B, H) leaves) took."""
  return adapted_steps(steps, adaptation).mean()


def changed_actions(net, adaptation: Adaptation, theta, phi, steps: Step, pooled=()) -> jax.Array:
  """(B,) bool: at some step after its first inner step the adapted parameters' greedy action is not θ₀'s on the
  same observations (both replayed along the episode as it was played)."""
  adapted, _ = replay(net, adaptation, theta, phi, steps, pooled)
  start, _ = replay(net, adaptation._replace(times=0), theta, phi, steps)
  after = steps.alive & (jnp.arange(steps.alive.shape[1]) >= adaptation.every)  # before the first step θ is θ₀
  return jnp.any(after & (jnp.argmax(adapted, -1) != jnp.argmax(start, -1)), 1)


def meta_loss(net, adaptation: Adaptation, params, steps: Step, learning, critic=None, pooled=()):
  """The A2C loss of B recorded episodes (steps: (B, H) leaves) replayed from θ₀ with their adaptations, and the
  metrics: GAE over each episode, no bootstrap past its end (SAVN's R = 0 at the last step). The advantages and
  returns are constants computed from `critic` (B, H) values (None: the replay's own)."""
  logits, values = replay(net, adaptation, params["net"], params["loss"], steps, pooled)
  tm = lambda x: jnp.swapaxes(x, 0, 1)  # noqa: E731  (B, H, ...) -> (H, B, ...)
  alive = tm(steps.alive)
  ends = alive & ~jnp.concatenate([alive[1:], jnp.zeros_like(alive[:1])])  # the last step of each episode
  rewards = jnp.where(alive, tm(steps.reward), 0.0)
  critic = jax.lax.stop_gradient(values if critic is None else critic)
  adv, ret = ac.gae(
    rewards, tm(critic), ends, jnp.zeros(alive.shape[1], values.dtype), learning.gamma, learning.gae_lambda
  )
  return ac.a2c_loss(
    tm(logits), tm(values), tm(steps.action), adv, ret, learning.value_coef, learning.entropy, mask=alive
  )


# SAVN's meta-training (adaptation.times 0: episodic A2C) of `cfg.seeds` seeds vmapped (axis "seeds"), B = cfg.envs
# episodes an update drawn from the training pool, with the project's clipped Adam on θ₀ and φ together.


def _optimizer(cfg: SavnConfig):
  return optim.clipped(optim.adam(cfg.learning.lr), cfg.learning.max_grad_norm)


def meta_init(cfg: SavnConfig, net, adaptation: Adaptation, key, tasks, start=None) -> LearnerState:
  """Every seed's θ₀ (with the tasks' prior graphs; or each seed's own `start` (S, ...), a trained network), φ and
  optimizer state (leading axis S)."""

  def seed(key, start):
    k_net, k_loss, k_run = jax.random.split(key, 3)
    theta = net.with_prior(net.init(k_net), tasks.graphs) if start is None else start
    params = {"net": theta, "loss": learned_loss(adaptation.every).init(k_loss)}
    return LearnerState(params, _optimizer(cfg).init(params), k_run, jnp.zeros((), jnp.int32))

  return jax.vmap(seed, out_axes=SEED_AXES)(jax.random.split(key, cfg.seeds), start)


def meta_update(cfg: SavnConfig, env: ObjectNav, net, adaptation: Adaptation, state: LearnerState, tasks):
  """One seed's meta-update (under a vmap named "seeds"): (state, curves)."""
  B, horizon = cfg.envs, env.spec.actions["max_steps"]
  k_task, k_play, key = jax.random.split(state.key, 3)
  pool: Pool = tasks.pool
  idx = jax.random.randint(k_task, (B,), 0, jax.tree_util.tree_leaves(pool.params)[0].shape[0])
  obs, env_state = jax.tree_util.tree_map(lambda x: x[idx], (pool.obs, pool.state))
  theta, phi = state.params["net"], state.params["loss"]
  pooled = ("seeds",)
  # mode 1: actions sampled from π
  steps, _ = play(env, net, adaptation, theta, phi, task_params(pool, idx), obs, env_state, k_play, 1, horizon, pooled)
  loss = lambda p: meta_loss(net, adaptation, p, steps, cfg.learning, pooled=pooled)  # noqa: E731
  grads, losses = jax.grad(loss, has_aux=True)(state.params)
  params, opt_state = _optimizer(cfg).update(grads, state.opt_state, state.params)
  played = episodes_of(steps)
  curves = {
    "episodes": jnp.float32(B),
    "success": played.success.mean(),
    "spl": spl(played, tasks.optimal[idx]).mean(),
    "return": jnp.sum(jnp.where(steps.alive, steps.reward, 0.0), 1).mean(),
    "length": played.steps.mean(),
    "inner_steps": inner_steps(steps, adaptation),
    **losses,
  }
  return state._replace(params=params, opt_state=opt_state, key=key), curves


def meta_run(cfg: SavnConfig, env: ObjectNav, net, adaptation: Adaptation, state: LearnerState, n: int, tasks):
  """n meta-updates of every seed: (state, curves {name: (S, n)})."""
  return seed_updates(lambda st: meta_update(cfg, env, net, adaptation, st, tasks), state, n, axis_name="seeds")
