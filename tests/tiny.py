"""Tiny settings the tests share: a two-room house spec and an objnav config that trains in seconds."""

import tomllib

from jaxnav.algos.on_policy import Learning
from jaxnav.nn.actor_critic import Network
from jaxnav.spec import DEFAULT_SPEC_PATH, parse_spec
from jaxnav.tasks.objnav.config import ObjNavConfig, Scenes


def tiny_toml() -> str:
  """Two rooms, 9 rays, 30-step episodes: a house small enough to learn in seconds (the default spec edited)."""
  text = DEFAULT_SPEC_PATH.read_text()
  for old, new in (
    ("grid = [3, 3]", "grid = [1, 2]"),
    ("min_rooms = 5", "min_rooms = 2"),
    ("max_rooms = 8", "max_rooms = 2"),
    ("rays = 33", "rays = 9"),
    ("max_steps = 100", "max_steps = 30"),
  ):
    assert old in text, old
    text = text.replace(old, new)
  return text


def tiny_spec():
  return parse_spec(tomllib.loads(tiny_toml()))


def tiny_config(**kw) -> ObjNavConfig:
  return ObjNavConfig(
    envs=32,
    rollout=10,
    seeds=2,
    env_steps=32 * 10 * 120,
    learning=Learning(lr=3e-3, entropy=0.01),
    network=Network(hidden=32),
    scenes=Scenes(pool=32, train_horizon=30, eval_horizon=30),
    **kw,
  )
