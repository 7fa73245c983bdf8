"""Environments: pure `reset`/`step` functions with explicit params (gymnax style)."""

from jaxnav.envs.objnav import ACTIONS, EnvParams, EnvState, ObjectNav
from jaxnav.envs.roomnav import RoomNav

__all__ = ["ACTIONS", "EnvParams", "EnvState", "ObjectNav", "RoomNav"]
