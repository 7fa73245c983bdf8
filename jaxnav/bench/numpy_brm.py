"""The roomnav bench's peer: BRM-guided graph-level episodes as a numpy user writes them, one episode after another
(the same model, controller and random draws as jaxnav.tasks.roomnav.roadmap; tests/test_roomnav.py checks
they give the same outcomes)."""

import numpy as np

RANDOM, PURE, BRM = 0, 1, 2
EPS = 1e-4  # the posterior's floor and 1 − its ceiling, as jaxnav's


def log_posterior(rooms, psi0, psi1, pos, neg):
  w0 = np.log1p(-rooms) + neg * np.log1p(-psi0) + pos * np.log(psi0)
  w1 = np.log(rooms) + neg * np.log(psi1) + pos * np.log1p(-psi1)
  return np.clip(-np.logaddexp(w0 - w1, 0.0), np.float32(np.log(EPS)), np.float32(np.log1p(-EPS)))  # stays float32


def plan(log_p, current: int, goal: int) -> int:
  """The first sub-target of the most likely path from type `current` to `goal` (Bellman-Ford on −log p)."""
  if current == goal:
    return goal
  K = len(log_p)
  cost = -log_p
  d = np.full(K, np.inf, np.float32)
  d[goal] = 0.0
  for _ in range(K - 1):
    d = np.minimum(d, (cost + d[None, :]).min(1))
  via = cost[current] + d
  via[current] = np.inf
  return int(np.argmin(via))


def play(rooms, psi0, psi1, room_type, door, cost, spawn, target, draws, policy, N, horizon):
  """(success, steps, decisions) of one episode (arguments: numpy arrays of one roadmap.Episode)."""
  K = len(rooms)
  pos, neg = np.zeros((K, K), np.float32), np.zeros((K, K), np.float32)  # float32 as jaxnav: the same near-ties
  off = 1.0 - np.eye(K, dtype=np.float32)
  cell, t, seg_t, sub, decisions, need = int(spawn), 0, 0, int(target), 0, True
  bits = np.zeros(K, bool)
  bits[room_type[cell]] = True
  for draw in draws:
    if need:
      if decisions > 0:
        b = bits.astype(np.float32)
        pos += np.outer(b, b) * off
        neg += (b[:, None] + b[None, :] == 1) * off
      sub = plan(log_posterior(rooms, psi0, psi1, pos, neg), room_type[cell], target) if policy == BRM else target
      bits = np.zeros(K, bool)
      bits[room_type[cell]] = True
      seg_t, decisions = 0, decisions + 1
    doors = np.flatnonzero(door[cell])
    goal = doors[room_type[doors] == sub]
    nxt = goal[0] if len(goal) and policy != RANDOM else doors[int(np.floor(draw * len(doors)))]
    t += cost[cell, nxt]
    seg_t += cost[cell, nxt]
    cell = nxt
    bits[room_type[cell]] = True
    if room_type[cell] == target and t <= horizon:
      return True, t, decisions
    if t >= horizon:
      break
    need = seg_t >= N or room_type[cell] == sub
  return False, horizon + 1, decisions
