"""A corridor with the target at its far end, out of view at the spawn: the smallest task that needs navigating
(brax's fast.py idea: a learner's end-to-end check in seconds, with ObjectNav's actions, observation and reward).

The robot starts at one end facing along the corridor; every ray sees straight ahead: the far end (the target's
class within `visible_distance`, else wall) or, turned round, the wall behind. Done succeeds with the target in
view, so a policy succeeds only by driving at least `length − visible_distance` metres first.
"""

import jax
import jax.numpy as jnp

from jaxnav import struct
from jaxnav import world as world_lib
from jaxnav.envs.objnav import ACTIONS, DONE, LEFT, MOVE, RIGHT, STEP_PENALTY, SUCCESS_REWARD
from jaxnav.spec import SceneSpec, default_spec

WALL = 1  # the scan's class of a wall


@struct.dataclass
class CorridorParams:
  target: jax.Array  # () int32 index into spec.target_names
  length: jax.Array  # () metres from the spawn to the far end


@struct.dataclass
class CorridorState:
  x: jax.Array  # () metres from the spawn end
  heading: jax.Array  # () +1 towards the target, −1 back
  t: jax.Array  # () int32 steps taken
  visible: jax.Array  # () bool, target in view in the last observation


class Corridor:
  """`reset`/`step` as ObjectNav's (same actions, observation keys and reward) in corridors of `lengths` (min, max)
  metres, each task's drawn uniformly: the nearest far ends come into view after a move or two (where a learner
  first meets a reward), the farthest after many. Both must exceed the spec's visible distance."""

  def __init__(self, spec: SceneSpec | None = None, lengths: tuple = (1.75, 4.0)):
    self.spec = spec if spec is not None else default_spec()
    if not self.spec.sensor["visible_distance"] < lengths[0] <= lengths[1]:
      raise ValueError(f"corridor lengths {lengths} must exceed the visible distance and be increasing")
    self.lengths = lengths
    self.num_classes = len(self.spec.class_names)
    self.num_actions = len(ACTIONS)
    self.target_names = self.spec.target_names

  def sample_params(self, key: jax.Array, allowed: jax.Array | None = None) -> CorridorParams:
    """A corridor length and a target class among the `allowed` ((T,) bool; None: all)."""
    k_target, k_length = jax.random.split(key)
    allowed = jnp.ones(self.spec.num_targets, bool) if allowed is None else jnp.asarray(allowed, bool)
    target = jax.random.categorical(k_target, jnp.where(allowed, 0.0, -jnp.inf)).astype(jnp.int32)
    return CorridorParams(target, jax.random.uniform(k_length, (), minval=self.lengths[0], maxval=self.lengths[1]))

  def pose(self, state: CorridorState) -> jax.Array:
    """(3,) x, y, yaw."""
    return jnp.stack([state.x, jnp.zeros(()), jnp.where(state.heading > 0, 0.0, jnp.pi)])

  def reset(self, key: jax.Array, params: CorridorParams):
    del key
    state = CorridorState(jnp.zeros(()), jnp.ones(()), jnp.zeros((), jnp.int32), jnp.zeros((), bool))
    obs, visible = self.observe(state, params)
    return obs, state.replace(visible=visible)

  def step(self, key: jax.Array, state: CorridorState, action: jax.Array, params: CorridorParams):
    del key
    a = self.spec.actions
    heading = jnp.where((action == LEFT) | (action == RIGHT), -state.heading, state.heading)
    move = jnp.where(action == MOVE, a["move_distance"], 0.0) * state.heading
    x = jnp.clip(state.x + move, 0.0, params.length)
    t = state.t + 1
    success = (action == DONE) & state.visible
    reward = STEP_PENALTY + jnp.where(success, SUCCESS_REWARD, 0.0)
    done = (action == DONE) | (t >= a["max_steps"])
    state = CorridorState(x, heading, t, state.visible)
    obs, visible = self.observe(state, params)
    info = {"success": success, "truncated": done & (action != DONE), "pose": self.pose(state), "steps": t}
    return obs, state.replace(visible=visible), reward, done, info

  def observe(self, state: CorridorState, params: CorridorParams):
    """Every ray sees what lies straight ahead: (observation dict, whether the target is in view)."""
    rays = self.spec.sensor["rays"]
    ahead = jnp.where(state.heading > 0, params.length - state.x, state.x)
    visible = (state.heading > 0) & (ahead <= self.spec.sensor["visible_distance"])
    cls = jnp.full(rays, jnp.where(visible, 2 + self.spec.num_furniture + params.target, WALL), jnp.int32)
    obs = {
      "depth": jnp.full(rays, jnp.minimum(ahead, self.spec.sensor["max_range"])),  # (R,) metres
      "classes": cls,  # (R,) class ids
      "views": world_lib.view_classes(cls, self.num_classes),  # (3, classes)
      "room": jnp.zeros(self.spec.num_rooms, bool),  # (K,) no rooms
      "target": params.target,  # () target index
    }
    return obs, visible
