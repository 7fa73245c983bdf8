"""MuJoCo C twin of ObjectNav: the exported MJCF stepped by `mj_step`, observed with `mj_multiRay`.

The reference that MJX is checked against, and the peer the env benchmark races (through gymnasium).
"""
import math

import gymnasium as gym
import mujoco
import numpy as np

from jaxnav import world as world_lib
from jaxnav.envs.objnav import ACTIONS, DONE, LEFT, MOVE, RIGHT, STEP_PENALTY, SUCCESS_REWARD
from jaxnav.spec import SceneSpec
from jaxnav.wrappers.gym import observation_space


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
    self.groups = np.array(world_lib.RAY_GROUPS, np.uint8)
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

  def scan(self):
    """(R,) depth and (R,) class ids, as world.ray_scan."""
    x, y, yaw = self.data.qpos.tolist()
    ang = yaw + self._angles
    np.cos(ang, out=self._vec[:, 0])
    np.sin(ang, out=self._vec[:, 1])
    pnt = np.array([x, y, self.spec.sensor["height"]])
    max_range = self.spec.sensor["max_range"]
    mujoco.mj_multiRay(self.model, self.data, pnt, self._vec.ravel(), self.groups, 1, self.robot_body, self._ids,
                       self._dist, None, len(ang), max_range)
    hit = (self._ids >= 1) & (self._dist >= 0) & (self._dist <= max_range)
    return np.where(hit, self._dist, max_range), np.where(hit, self.cls[np.maximum(self._ids, 0)], 0)


class MujocoObjectNav(gym.Env):
  """ObjectNav on one exported scene with MuJoCo C; observation as jaxnav's (depth, classes, views, room)."""
  metadata = {"render_modes": []}

  def __init__(self, spec: SceneSpec, xml: str, geom_cls, spawn, room_type, target: int):
    self.scene = MujocoScene(spec, xml, geom_cls)
    self.spec, self.spawn, self.room_type, self.target = spec, np.asarray(spawn), np.asarray(room_type), target
    self.target_cls = 2 + spec.num_furniture + target
    self.observation_space = observation_space(spec)
    self.action_space = gym.spaces.Discrete(len(ACTIONS))
    n = spec.sensor["rays"]
    self._sector = (np.arange(n) * 3) // n
    self._n_cls = len(spec.class_names)

  def _obs(self):
    depth, cls = self.scene.scan()
    views = np.zeros((3, self._n_cls), np.int8)
    views[self._sector, cls] = 1
    views[:, 0] = 0
    q = self.scene.data.qpos
    rows, cols = self.spec.grid
    col = min(max(int(q[0] // self.spec.cell_size), 0), cols - 1)
    row = min(max(int(q[1] // self.spec.cell_size), 0), rows - 1)
    room = np.zeros(self.spec.num_rooms, np.int8)
    if self.room_type[row * cols + col] >= 0:
      room[self.room_type[row * cols + col]] = 1
    self._visible = bool(((cls == self.target_cls) & (depth <= self.spec.sensor["visible_distance"])).any())
    return {"depth": depth.astype(np.float32), "classes": cls.astype(np.int32), "views": views, "room": room,
            "target": self.target}

  def reset(self, *, seed=None, options=None):
    super().reset(seed=seed)
    self.scene.reset(self.spawn)
    self._t = 0
    return self._obs(), {}

  def step(self, action):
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
    reward = STEP_PENALTY + (SUCCESS_REWARD if success else 0.0)
    return self._obs(), reward, terminated, truncated, {"success": success}
