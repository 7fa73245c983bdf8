"""BRM's LSTM-controller baseline trained by A2C over its sub-task proposals (appendix D): whole guided episodes in
the MJX houses with the frozen sub-policy, −penalty a proposed sub-task, +bonus on reaching the target, the
return discounted per proposal, normalised advantages. Vmapped over seeds; resumable chunks of updates."""

import jax
import jax.numpy as jnp

from jaxnav import optim
from jaxnav.algos import a2c_ppo as ac
from jaxnav.fit import SEED_AXES, Learner, LearnerState, seed_updates
from jaxnav.tasks.roomnav import guided
from jaxnav.tasks.roomnav.config import Controller

CURVES = ("success", "decisions", "loss", "entropy")


def returns(steps: guided.Step, penalty: float, bonus: float, gamma: float) -> jax.Array:
  """(H, E) the discounted return from each decision on (read only where `decided`): the rewards from one decision
  to the next (−penalty for proposing, +bonus on success) are one step of the semi-MDP."""
  reward = -penalty * steps.decided + bonus * steps.success

  def back(carry, s):
    future, acc = carry  # the return from the next decision on; rewards since this step
    decided, r = s
    acc = acc + r
    g = acc + gamma * future
    return (jnp.where(decided, g, future), jnp.where(decided, 0.0, acc)), g

  n = reward.shape[1]
  _, g = jax.lax.scan(back, (jnp.zeros(n), jnp.zeros(n)), (steps.decided, reward), reverse=True)
  return g


def loss(net: guided.ControllerNet, params, steps: guided.Step, ret, entropy: float):
  """A2C over the proposals of a batch of episodes: the LSTM replayed along the steps, advancing only where it
  decided."""
  n = steps.decided.shape[1]
  zeros = jnp.zeros((n, net.hidden))

  def f(core, s):
    new, logits, value = net.apply(params, core, s.x)
    core = jax.tree_util.tree_map(lambda a, b: jnp.where(s.decided[:, None], a, b), new, core)
    return core, (logits, value)

  _, (logits, values) = jax.lax.scan(f, (zeros, zeros), steps)
  mask = steps.decided.astype(jnp.float32)
  adv = jax.lax.stop_gradient(ret - values)
  mean = jnp.sum(adv * mask) / jnp.maximum(mask.sum(), 1)
  std = jnp.sqrt(jnp.sum((adv - mean) ** 2 * mask) / jnp.maximum(mask.sum(), 1))
  adv = (adv - mean) / (std + 1e-8)
  return ac.a2c_loss(logits, values, steps.sub, adv, ret, 0.5, entropy, mask=mask)


def make_trainer(cfg: Controller, play, net: guided.ControllerNet, tasks_of, n_steps: int) -> Learner:
  """init(key, sub_params (S, ...), model) -> LearnerState (S, ...); run(state, n, sub_params, model) ->
  (state, curves {name: (S, n)}). `tasks_of(key)` draws one update's training tasks; `n_steps` is N."""
  opt = optim.adam(cfg.controller_lr)

  def init(key, sub_params, model):
    del model

    def one(k):
      k_p, k_run = jax.random.split(k)
      params = net.init(k_p)
      return LearnerState(params, opt.init(params), k_run, jnp.zeros((), jnp.int32))

    seeds = jax.tree_util.tree_leaves(sub_params)[0].shape[0]
    return jax.vmap(one, out_axes=SEED_AXES)(jax.random.split(key, seeds))

  def update(state: LearnerState, sub_params, model):
    k_tasks, k_play, key = jax.random.split(state.key, 3)
    outcome, steps = play(sub_params, state.params, model, tasks_of(k_tasks), k_play, guided.LSTM, n_steps)
    ret = returns(steps, cfg.subtask_penalty, cfg.success_bonus, cfg.controller_gamma)
    grads, metrics = jax.grad(lambda p: loss(net, p, steps, ret, cfg.controller_entropy), has_aux=True)(state.params)
    params, opt_state = opt.update(grads, state.opt_state, state.params)
    curves = {
      "success": outcome.success.mean(),
      "decisions": outcome.decisions.mean().astype(jnp.float32),
      "loss": metrics["policy_loss"],
      "entropy": metrics["entropy"],
    }
    return state._replace(params=params, opt_state=opt_state, key=key), curves

  def run(state: LearnerState, n: int, sub_params, model):
    return seed_updates(update, state, n, (sub_params, model), (0, 0))

  return Learner(init, run)
