"""The roomnav side of training: its envs and splits, the sub-policy network and its on-policy trainer."""

import jax

from jaxnav.algos import on_policy
from jaxnav.envs.roomnav import RoomNav, room_distance
from jaxnav.nn import actor_critic
from jaxnav.spec import with_horizon
from jaxnav.splits import layout_keys
from jaxnav.tasks.roomnav.config import RoomNavConfig
from jaxnav.wrappers.episode import EpisodeStats


def make_env(cfg: RoomNavConfig, spec, horizon: int) -> RoomNav:
  return RoomNav(with_horizon(spec, horizon), spec.ruleset("keys"))


def split_tasks(env: RoomNav, first: int, n: int):
  """(n,) RoomNav tasks of layout seeds first .. first + n − 1 (house and target room both drawn from the seed)."""
  return jax.vmap(env.sample_params)(layout_keys(first, n))


def subpolicy_net(cfg: RoomNavConfig, env: RoomNav):
  """The target-room-conditioned sub-policy: the plain actor-critic over room-type targets."""
  return actor_critic.from_config(cfg.network, env.spec, env.num_actions, "plain", env.target_names)


def make_trainer(cfg: RoomNavConfig, env: RoomNav) -> on_policy.Trainer:
  """The sub-policy's on-policy trainer; SPL's optimal path is the metres from the spawn to the target room."""
  stats = EpisodeStats(env, lambda p: room_distance(env.spec, p.layout, p.target, p.layout.spawn[:2]))
  return on_policy.make_trainer(
    stats, subpolicy_net(cfg, env), cfg.learning, cfg.algo, cfg.envs, cfg.rollout, cfg.seeds, updates=cfg.updates
  )


def training_tasks(trainer: on_policy.Trainer, cfg: RoomNavConfig) -> on_policy.Tasks:
  """The sub-policy's auto-reset pool: layout seeds 0 .. pool − 1 (its states hold each task's metres to the target
  room)."""
  return trainer.tasks(split_tasks(trainer.env, 0, cfg.pool))
