"""The objnav side of training: its envs, networks and training tasks, handed to the shared on-policy trainer
(jaxnav.algos.on_policy) and to the episodic trainers (SAVN, text-MAML)."""

from typing import NamedTuple

import jax

from jaxnav import devices, geodesic, priors, splits
from jaxnav.algos import on_policy
from jaxnav.envs.objnav import DONE, ObjectNav
from jaxnav.nn import actor_critic
from jaxnav.nn.actor_critic import Network
from jaxnav.priors import Priors
from jaxnav.spec import SceneSpec, with_horizon
from jaxnav.tasks.objnav.config import ObjNavConfig, SavnConfig, Scenes
from jaxnav.wrappers.autoreset import AutoReset, Pool
from jaxnav.wrappers.episode import EpisodeStats


class EpisodicTasks(NamedTuple):
  """The episodic trainers' tasks: the plain env's pool, each task's metres to its nearest success viewpoint (P,)
  (for SPL), and the prior graphs counted in the first training houses."""

  pool: Pool
  optimal: jax.Array
  graphs: priors.Graphs


def make_env(
  scenes: Scenes,
  spec: SceneSpec,
  horizon: int,
  false_done: float = 0.0,
  auto_success: bool = False,
  progress: float = 0.0,
) -> ObjectNav:
  """The objnav env of the houses' rule set, its episodes `horizon` steps long."""
  spec = with_horizon(spec, horizon)
  rules = spec.ruleset(scenes.ruleset)
  return ObjectNav(spec, rules, false_done=false_done, auto_success=auto_success, progress=progress)


def make_net(
  network: Network,
  priors: Priors,
  spec: SceneSpec,
  num_actions: int,
  agent: str = "plain",
  targets=None,
  done_bias: float = 0.0,
):
  """The actor-critic of `network` for `agent` (MGRL grows its graph by `priors`' structure count); its Done logit
  starts at `done_bias`."""
  net = actor_critic.from_config(network, spec, num_actions, agent, targets, priors.structure_count)
  if not done_bias:
    return net

  def init(key):
    params = net.init(key)
    return {**params, "policy": {**params["policy"], "b": params["policy"]["b"].at[DONE].set(done_bias)}}

  return net._replace(init=init)


NEVER = -1e9  # a logit no action is drawn at; finite, so its probability times its log-probability stays 0


def without_done(net: actor_critic.ActorCritic) -> actor_critic.ActorCritic:
  """The network with no Done action: its Done logit masked in every output (the auto-success setting, where the
  env ends an episode on sight). The parameters keep their shape, so a start trained with Done plays without it."""

  def mask(logits):
    return logits.at[..., DONE].set(NEVER)

  def apply(params, carry, obs, prev_action):
    carry, logits, value = net.apply(params, carry, obs, prev_action)
    return carry, mask(logits), value

  def unroll(*args, **kwargs):
    logits, *rest = net.unroll(*args, **kwargs)
    return (mask(logits), *rest)

  return net._replace(apply=apply, unroll=unroll)


def training_params(env: ObjectNav, sc: Scenes, n: int):
  """The first n training tasks (layout seeds 0 .. n − 1, trained targets): EnvParams (n, ...); with
  `train_tasks = "search"` each drawn as the evaluation tasks are (splits.navigable_tasks)."""
  unseen = splits.held_out(env.spec, sc.held_out_targets)
  if sc.train_tasks == "search" and sc.min_moves:
    return splits.navigable_tasks(env, 0, n, ~unseen, sc.min_moves, sc.search_tries)[0]
  return splits.training_params(env, unseen, n)


def make_trainer(
  cfg: ObjNavConfig,
  spec: SceneSpec,
  algo: str = "a2c",
  env: ObjectNav | None = None,
  agent: str = "plain",
  net: actor_critic.ActorCritic | None = None,
) -> on_policy.Trainer:
  """The on-policy trainer of one algorithm and agent; `env` replaces the default training env (tests: a tiny
  fixed house); `net` replaces the agent's network (the bench races brax's MLPs)."""
  if env is None:  # the training env: the reward may penalise a false Done (evaluation never reads rewards)
    env = make_env(cfg.scenes, spec, cfg.scenes.train_horizon, cfg.false_done, progress=cfg.progress)
  if net is None:
    net = make_net(cfg.network, cfg.priors, env.spec, env.num_actions, agent, env.target_names, cfg.done_bias)
  stats = EpisodeStats(env, lambda p: geodesic.success_distance(env.spec, p, p.layout.spawn[:2]))
  return on_policy.make_trainer(stats, net, cfg.learning, algo, cfg.envs, cfg.rollout, cfg.seeds, cfg.updates)


def state_sharding(d: int, like):
  """The env batch (axis 1 of the per-seed env state) split over `d` devices; parameters replicated."""
  if d == 1:
    return None
  split = devices.batch_sharding(d, like.env, axis=1)
  whole = devices.replicated(split, like)
  return whole._replace(env=split)


def training_tasks(trainer: on_policy.Trainer, cfg: ObjNavConfig) -> on_policy.Tasks:
  """The on-policy trainer's pool (layout seeds 0 .. pool − 1, trained targets) and the graph agents' priors."""
  params = training_params(trainer.env.env, cfg.scenes, cfg.scenes.pool)  # drawn in the env EpisodeStats wraps
  return trainer.tasks(params, priors.from_houses(cfg.priors, trainer.env.spec, params.layout))


def episodic_tasks(env: ObjectNav, cfg: SavnConfig) -> EpisodicTasks:
  """The training pool (layout seeds 0 .. pool − 1, trained targets), each task's metres to success, the priors."""
  params = training_params(env, cfg.scenes, cfg.scenes.pool)
  optimal = jax.vmap(lambda p: geodesic.success_distance(env.spec, p, p.layout.spawn[:2]))(params)
  return EpisodicTasks(AutoReset(env).pool_of(params), optimal, priors.from_houses(cfg.priors, env.spec, params.layout))


def run_name(algo: str, agent: str) -> str:
  """How a trained (algorithm, agent) pair is named in summaries and checkpoints: the graph agent's name under
  A2C (the papers' algorithm), the algorithm's for the plain network, both joined otherwise."""
  if agent == "plain":
    return algo
  return agent if algo == "a2c" else f"{agent}_{algo}"
