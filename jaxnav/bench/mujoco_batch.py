"""The env bench's MuJoCo 4 peer: ObjectNav over many exported scenes in one `mujoco.batch.Batch`.

What a MuJoCo 4 user writes for speed: every simulation on its own exported house (`set_models`), stepped on C's
thread pool; the go-to-pose controller, the transition and the observation vectorised in numpy over the batch, the
33-ray scan by `Batch.ray` (C, threaded), observations written into preallocated (n, ...) arrays. It plays what
`mujoco_c.MujocoObjectNav` plays, env for env (tests/test_mujoco_batch.py).
"""

import math

import mujoco
import numpy as np
from mujoco import batch as mj_batch

from jaxnav.envs.objnav import DONE, LEFT, MOVE, RIGHT, STEP_PENALTY, SUCCESS_REWARD
from jaxnav.mujoco_c import RAY_GROUPS, batch_observation
from jaxnav.spec import SceneSpec


def velocity_commands(pose: np.ndarray, goal: np.ndarray, robot: dict, out: np.ndarray) -> None:
  """world.velocity_command for (n, 3) poses and goals, written into out (n, 3)."""
  vx, vy = robot["gain"] * (goal[:, 0] - pose[:, 0]), robot["gain"] * (goal[:, 1] - pose[:, 1])
  scale = np.minimum(1.0, robot["max_speed"] / np.maximum(np.hypot(vx, vy), 1e-9))
  err = goal[:, 2] - pose[:, 2]
  w = robot["gain"] * np.arctan2(np.sin(err), np.cos(err))
  out[:, 0], out[:, 1] = vx * scale, vy * scale
  np.clip(w, -robot["max_turn_rate"], robot["max_turn_rate"], out=out[:, 2])


class BatchObjectNav:
  """ObjectNav on n exported scenes (xml, geom_cls, spawn, room_type, target), one simulation each, on `nthread`
  C threads (0: all cores). `step(actions)` acts, restarts the finished episodes in the same step and observes into
  `obs` (the (n, ...) arrays of `mujoco_c.batch_observation`)."""

  def __init__(self, spec: SceneSpec, scenes: list, nthread: int = 0):
    models = [mujoco.MjModel.from_xml_string(s[0]) for s in scenes]
    n = len(scenes)
    self.spec, self.n = spec, n
    self.batch = mj_batch.Batch(models[0], n, nthread=nthread)
    self.batch.set_models(models)
    self.qpos, self.ctrl = self.batch.bind("qpos"), self.batch.bind("ctrl")
    # class of each geom id as ray-cast: floor, the scene's obstacles, the robot
    self.geom_cls = np.stack([np.concatenate([[0], np.asarray(s[1]), [0]]) for s in scenes]).astype(np.int32)
    self.spawn = np.stack([np.asarray(s[2], np.float64) for s in scenes])  # (n, 3)
    self.room_type = np.stack([np.asarray(s[3]) for s in scenes])  # (n, cells)
    self.target_cls = 2 + spec.num_furniture + np.array([s[4] for s in scenes])  # (n,)
    self.robot_body = models[0].nbody - 1
    self.groups = np.array(RAY_GROUPS, np.uint8)
    r = spec.sensor["rays"]
    half = math.radians(spec.sensor["fov_deg"]) / 2
    self._angles = np.linspace(half, -half, r)  # (R,) left to right of the heading
    self._sector = (np.arange(r) * 3) // r  # 0 left, 1 front, 2 right
    self._pnt = np.zeros((n, r, 3))
    self._pnt[:, :, 2] = spec.sensor["height"]
    self._vec = np.zeros((n, r, 3))
    self._goal, self._cmd = np.zeros((n, 3)), np.zeros((n, 3))
    self.obs = batch_observation(spec, n)
    self.t, self.visible = np.zeros(n, np.int64), np.zeros(n, bool)
    self.restart()
    self.observe()

  def restart(self, ids: np.ndarray | None = None) -> None:
    """New episodes (at their spawn poses) in the simulations `ids` (None: all); not yet observed."""
    ids = np.arange(self.n) if ids is None else ids
    self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
    self.qpos[ids] = self.spawn[ids]
    self.batch.forward(ids)
    self.t[ids] = 0

  def observe(self) -> None:
    """The semantic scan and the observation of every simulation, into `obs`; whether each target is visible."""
    o, s, q = self.obs, self.spec.sensor, self.qpos
    ang = q[:, 2:3] + self._angles  # (n, R)
    np.cos(ang, out=self._vec[:, :, 0])
    np.sin(ang, out=self._vec[:, :, 1])
    self._pnt[:, :, :2] = q[:, None, :2]
    dist, ids = self.batch.ray(self._pnt, self._vec, geomgroup=self.groups, bodyexclude=self.robot_body)
    hit = (ids >= 1) & (dist >= 0) & (dist <= s["max_range"])  # (n, R)
    o["depth"][:] = np.where(hit, dist, s["max_range"])
    o["classes"][:] = np.where(hit, np.take_along_axis(self.geom_cls, np.maximum(ids, 0), 1), 0)
    o["views"][:] = 0
    o["views"][np.arange(self.n)[:, None], self._sector, o["classes"]] = 1
    o["views"][:, :, 0] = 0
    rows, cols = self.spec.grid
    col = np.clip((q[:, 0] // self.spec.cell_size).astype(np.int64), 0, cols - 1)
    row = np.clip((q[:, 1] // self.spec.cell_size).astype(np.int64), 0, rows - 1)
    kind = self.room_type[np.arange(self.n), row * cols + col]
    o["room"][:] = 0
    o["room"][kind >= 0, kind[kind >= 0]] = 1
    self.visible = ((o["classes"] == self.target_cls[:, None]) & (o["depth"] <= s["visible_distance"])).any(1)

  def transition(self, actions: np.ndarray) -> tuple:
    """Acts (n,) actions (not observed yet): (n,) reward, terminated, truncated, success."""
    a, q, g = self.spec.actions, self.qpos, self._goal
    turn = math.radians(a["turn_deg"])
    move = np.where(actions == MOVE, a["move_distance"], 0.0)
    g[:, 0] = q[:, 0] + move * np.cos(q[:, 2])
    g[:, 1] = q[:, 1] + move * np.sin(q[:, 2])
    g[:, 2] = q[:, 2] + np.where(actions == LEFT, turn, 0.0) - np.where(actions == RIGHT, turn, 0.0)
    success = (actions == DONE) & self.visible
    for _ in range(self.spec.physics["substeps"]):  # the controller re-evaluated at every substep, as jaxnav's
      velocity_commands(q, g, self.spec.robot, self._cmd)
      self.ctrl[:] = self._cmd
      self.batch.step()
    self.t += 1
    terminated = actions == DONE
    truncated = ~terminated & (self.t >= a["max_steps"])
    return STEP_PENALTY + np.where(success, SUCCESS_REWARD, 0.0), terminated, truncated, success

  def step(self, actions: np.ndarray) -> tuple:
    """One env step of every simulation, finished episodes restarted and observed in the same step: (n,) reward,
    done (terminated or truncated)."""
    reward, terminated, truncated, _ = self.transition(np.asarray(actions))
    done = terminated | truncated
    if done.any():
      self.restart(np.flatnonzero(done))
    self.observe()
    return reward, done
