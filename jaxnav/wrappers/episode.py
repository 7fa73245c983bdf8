"""Episode statistics kept in the env state and reported when an episode ends (brax's EpisodeWrapper, PureJaxRL's
LogWrapper): the return with every reward the env gives (shaping included), the length, success and SPL."""

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from jaxnav import struct


@struct.dataclass
class EpisodeState:
  """The wrapped env's state and the running totals of its episode."""

  env: object
  optimal: jax.Array  # () metres of the shortest path to success (SPL's anchor), computed once at reset
  total: jax.Array  # () return so far
  length: jax.Array  # () env steps so far
  metres: jax.Array  # () driven so far (SPL's path length)
  xy: jax.Array  # (2,) where the robot stands


def spl(success, optimal, metres):
  """Success weighted by path length (Anderson et al. 2018): optimal / max(optimal, driven) where successful."""
  return jnp.where(success, optimal / jnp.maximum(jnp.maximum(optimal, metres), 1e-6), 0.0)


class EpisodeStats:
  """`env` (reset/step with info["success"] and info["pose"], pose(state) -> (3,)) whose step also reports
  info["episode"]: the episode's {return, length, success, spl} so far (read them where done).
  `optimal(params) -> ()` metres.
  Wrap it inside AutoReset so each pool task's optimal path is computed once, when the pool is made."""

  def __init__(self, env, optimal: Callable):
    self.env, self.optimal = env, optimal

  def __getattr__(self, name):  # spec, num_actions, target_names, sample_params ... of the wrapped env
    return getattr(self.env, name)

  def reset(self, key: jax.Array, params):
    obs, state = self.env.reset(key, params)
    zero = jnp.zeros((), jnp.float32)
    xy = self.env.pose(state)[:2]
    return obs, EpisodeState(state, self.optimal(params), zero, jnp.zeros((), jnp.int32), zero, xy)

  def step(self, key: jax.Array, state: EpisodeState, action: jax.Array, params):
    obs, inner, reward, done, info = self.env.step(key, state.env, action, params)
    xy = info["pose"][:2]
    total, length = state.total + reward, state.length + 1
    metres = state.metres + jnp.linalg.norm(xy - state.xy)
    episode = {
      "return": total,
      "length": length,
      "success": info["success"],
      "spl": spl(info["success"], state.optimal, metres),
    }
    state = EpisodeState(inner, state.optimal, total, length, metres, xy)
    return obs, state, reward, done, {**info, "episode": episode}


class Record(NamedTuple):
  """What an evaluation loop keeps of its E fixed episodes (each played once, to its end or the horizon: no
  auto-reset), step by step, as EpisodeStats keeps training's: leaves (E,) or (E, 2)."""

  alive: jax.Array  # bool: still running
  position: jax.Array  # (E, 2) where the robot stands (where it stopped, once ended)
  metres: jax.Array  # driven
  success: jax.Array  # bool
  steps: jax.Array  # int32, env steps taken
  done_at: jax.Array  # (E, 2) where Done was called (NaN if never)


def record_start(position: jax.Array) -> Record:
  """The record of E episodes about to start at `position` (E, 2)."""
  n = position.shape[0]
  return Record(
    jnp.ones(n, bool), position, jnp.zeros(n), jnp.zeros(n, bool), jnp.zeros(n, jnp.int32), jnp.full((n, 2), jnp.nan)
  )


def record_step(r: Record, info: dict, done: jax.Array, called: jax.Array) -> Record:
  """The record after one env step of every episode (its info's "pose", "success" and "steps"; `done`: the step
  ended it; `called`: its action was Done); an episode that had ended keeps its record."""
  alive, here = r.alive, info["pose"][:, :2]
  return Record(
    alive & ~done,
    jnp.where(alive[:, None], here, r.position),
    r.metres + jnp.where(alive, jnp.linalg.norm(here - r.position, axis=-1), 0.0),
    r.success | (alive & info["success"]),
    jnp.where(alive, info["steps"], r.steps),
    jnp.where((alive & called)[:, None], r.position, r.done_at),
  )
