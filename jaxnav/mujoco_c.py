"""MuJoCo C twin of ObjectNav: the exported MJCF stepped by `mj_step`, observed with `mj_multiRay`.

The reference that MJX is checked against, and the peer the env benchmark races (through gymnasium).
"""

import math

import gymnasium as gym
import jax
import mujoco
import numpy as np

from jaxnav import world as world_lib
from jaxnav.envs.objnav import ACTIONS, DONE, LEFT, MOVE, RIGHT, STEP_PENALTY, SUCCESS_REWARD
from jaxnav.spec import SceneSpec
from jaxnav.wrappers.gym import observation_space

RAY_GROUPS = (1, 0, 0, 0, 0, 0)  # rays see group 0 (walls, furniture, targets); the floor is group 1


def velocity_command(pose, goal, robot) -> tuple[float, float, float]:
  """world.velocity_command in plain Python floats (numpy per substep would dominate the peer's time)."""
  vx, vy = robot["gain"] * (goal[0] - pose[0]), robot["gain"] * (goal[1] - pose[1])
  speed = math.hypot(vx, vy)
  scale = min(1.0, robot["max_speed"] / max(speed, 1e-9))
  err = goal[2] - pose[2]
  err = math.atan2(math.sin(err), math.cos(err))
  w = max(-robot["max_turn_rate"], min(robot["max_turn_rate"], robot["gain"] * err))
  return vx * scale, vy * scale, w


class MujocoScene:
  """One exported scene in MuJoCo C: physics with the same controller, and the same semantic ray scan."""

  def __init__(self, spec: SceneSpec, xml: str, geom_cls: np.ndarray):
    self.spec = spec
    self.model = mujoco.MjModel.from_xml_string(xml)
    self.data = mujoco.MjData(self.model)
    self.cls = np.concatenate([[0], np.asarray(geom_cls), [0]]).astype(np.int32)  # floor, obstacles, robot
    self.robot_body = self.model.nbody - 1
    self.groups = np.array(RAY_GROUPS, np.uint8)
    r = spec.sensor["rays"]
    self._ids, self._dist = np.zeros(r, np.int32), np.zeros(r)
    half = math.radians(spec.sensor["fov_deg"]) / 2
    self._angles = np.linspace(half, -half, r)
    self._vec = np.zeros((r, 3))

  def reset(self, pose):
    mujoco.mj_resetData(self.model, self.data)
    self.data.qpos[:] = pose
    mujoco.mj_forward(self.model, self.data)

  def drive(self, goal):
    robot, d = self.spec.robot, self.data
    for _ in range(self.spec.physics["substeps"]):
      d.ctrl[:] = velocity_command(d.qpos.tolist(), goal, robot)
      mujoco.mj_step(self.model, d)

  def scan(self, depth: np.ndarray, cls: np.ndarray):
    """Writes the (R,) depth and (R,) class ids of world.ray_scan into `depth` and `cls`."""
    x, y, yaw = self.data.qpos.tolist()
    ang = yaw + self._angles
    np.cos(ang, out=self._vec[:, 0])
    np.sin(ang, out=self._vec[:, 1])
    pnt = np.array([x, y, self.spec.sensor["height"]])
    max_range = self.spec.sensor["max_range"]
    mujoco.mj_multiRay(
      self.model,
      self.data,
      pnt,
      self._vec.ravel(),
      self.groups,
      1,
      self.robot_body,
      self._ids,
      self._dist,
      None,
      len(ang),
      max_range,
    )
    hit = (self._ids >= 1) & (self._dist >= 0) & (self._dist <= max_range)
    np.copyto(depth, np.where(hit, self._dist, max_range))
    np.copyto(cls, np.where(hit, self.cls[np.maximum(self._ids, 0)], 0))


class MujocoObjectNav(gym.Env):
  """ObjectNav on one exported scene with MuJoCo C; observation as jaxnav's (depth, classes, views, room).

  The observation is written in place into `obs` (arrays shaped as one env's observation; rows of batch arrays
  in `lean_rollout`); the gymnasium `reset`/`step` return copies of it.
  """

  metadata = {"render_modes": []}

  def __init__(self, spec: SceneSpec, xml: str, geom_cls, spawn, room_type, target: int, obs: dict | None = None):
    self.scene = MujocoScene(spec, xml, geom_cls)
    self.spec, self.spawn, self.room_type, self.target = spec, np.asarray(spawn), np.asarray(room_type), target
    self.target_cls = 2 + spec.num_furniture + target
    self.observation_space = observation_space(spec)
    self.action_space = gym.spaces.Discrete(len(ACTIONS))
    n = spec.sensor["rays"]
    self._sector = (np.arange(n) * 3) // n
    self.obs = obs if obs is not None else {k: v[0] for k, v in batch_observation(spec, 1).items()}
    self._t, self._visible = 0, False

  def observe(self) -> None:
    o = self.obs
    self.scene.scan(o["depth"], o["classes"])
    o["views"][:] = 0
    o["views"][self._sector, o["classes"]] = 1
    o["views"][:, 0] = 0
    q = self.scene.data.qpos
    rows, cols = self.spec.grid
    col = min(max(int(q[0] // self.spec.cell_size), 0), cols - 1)
    row = min(max(int(q[1] // self.spec.cell_size), 0), rows - 1)
    o["room"][:] = 0
    if self.room_type[row * cols + col] >= 0:
      o["room"][self.room_type[row * cols + col]] = 1
    self._visible = bool(
      ((o["classes"] == self.target_cls) & (o["depth"] <= self.spec.sensor["visible_distance"])).any()
    )

  def restart(self) -> None:
    """A new episode in this scene (its spawn pose), observed."""
    self.scene.reset(self.spawn)
    self._t = 0
    self.observe()

  def transition(self, action: int) -> tuple[float, bool, bool, bool]:
    """Acts (the observation is not updated): reward, terminated, truncated, success."""
    a, q = self.spec.actions, self.scene.data.qpos
    move = a["move_distance"] if action == MOVE else 0.0
    turn = math.radians(a["turn_deg"])
    yaw = q[2] + (turn if action == LEFT else 0.0) - (turn if action == RIGHT else 0.0)
    goal = (q[0] + move * math.cos(q[2]), q[1] + move * math.sin(q[2]), yaw)
    success = action == DONE and self._visible
    self.scene.drive(goal)
    self._t += 1
    terminated = action == DONE
    truncated = not terminated and self._t >= a["max_steps"]
    return STEP_PENALTY + (SUCCESS_REWARD if success else 0.0), terminated, truncated, success

  def _copy(self) -> dict:
    return {**{k: v.copy() for k, v in self.obs.items()}, "target": self.target}

  def reset(self, *, seed=None, options=None):
    super().reset(seed=seed)
    self.restart()
    return self._copy(), {}

  def step(self, action):
    reward, terminated, truncated, success = self.transition(int(action))
    self.observe()
    return self._copy(), reward, terminated, truncated, {"success": success}


def export_scene(spec: SceneSpec, params, i: int) -> tuple:
  """MujocoObjectNav's scene arguments (xml, geom_cls, spawn, room_type, target) of task i of host (numpy)
  EnvParams with a leading batch axis."""
  geoms = jax.tree_util.tree_map(lambda x: x[i], params.geoms)
  spawn = params.layout.spawn[i]
  return (
    world_lib.to_mjcf(spec, geoms, spawn),
    params.geoms.cls[i],
    spawn,
    params.layout.room_type[i],
    int(params.target[i]),
  )


def batch_observation(spec: SceneSpec, n: int) -> dict:
  """Preallocated (n, ...) observation arrays, one row per env."""
  return {k: np.zeros((n,) + sp.shape, sp.dtype) for k, sp in observation_space(spec).items() if k != "target"}


def lean_envs(spec: SceneSpec, scenes: list, obs: dict) -> list:
  """MujocoObjectNav per scene (xml, geom_cls, spawn, room_type, target), observing into row i of `obs`."""
  return [MujocoObjectNav(spec, *s, obs={k: v[i] for k, v in obs.items()}) for i, s in enumerate(scenes)]


def lean_rollout(envs: list, actions: np.ndarray, reward: np.ndarray, done: np.ndarray) -> None:
  """The plain-C vector step a competent MuJoCo user writes: no gymnasium, observations written in place into
  preallocated rows, finished episodes restarted in the same step. actions (T, n); reward, done (n,) buffers."""
  for a in actions.tolist():
    for i, (env, action) in enumerate(zip(envs, a)):
      reward[i], terminated, truncated, _ = env.transition(action)
      done[i] = terminated or truncated
      if done[i]:
        env.restart()
      else:
        env.observe()
