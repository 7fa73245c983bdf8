"""The roomnav bench's strongest peer: numpy_brm's episodes compiled by numba — the loop over episodes, the posterior
and Bellman-Ford all in one machine-code function per process, float32 as jaxnav. libm's log and exp are not XLA's,
so a path-cost near-tie could still part them; tests/test_roomnav.py and the bench check the outcomes agree on
every episode they play."""

import numba
import numpy as np

RANDOM, PURE, BRM = 0, 1, 2
LO, HI = np.float32(np.log(1e-4)), np.float32(np.log1p(-1e-4))  # the posterior's clip, as jaxnav's (float64, cast)
INF = np.float32(np.inf)


@numba.njit(cache=True)
def _plan(rooms, psi0, psi1, pos, neg, current, goal, d, best, cost):
  """BRM's sub-target from type `current` (d, best, cost: (K,), (K,), (K, K) float32 scratch)."""
  if current == goal:
    return goal
  K = rooms.shape[0]
  a0, b0 = np.log1p(-psi0), np.log(psi0)
  a1, b1 = np.log(psi1), np.log1p(-psi1)
  for i in range(K):
    for j in range(K):
      p = rooms[i, j]
      w0 = np.log1p(-p) + neg[i, j] * a0 + pos[i, j] * b0
      w1 = np.log(p) + neg[i, j] * a1 + pos[i, j] * b1
      cost[i, j] = -min(max(-np.logaddexp(w0 - w1, np.float32(0.0)), LO), HI)
  for k in range(K):
    d[k] = INF
  d[goal] = 0.0
  for _ in range(K - 1):
    best[:] = d  # one Bellman-Ford round reads the previous round's costs only, as jaxnav's
    for i in range(K):
      for j in range(K):
        best[i] = min(best[i], cost[i, j] + d[j])
    d[:] = best
  pick, value = 0, INF
  for j in range(K):
    v = INF if j == current else cost[current, j] + d[j]
    if v < value:
      pick, value = j, v
  return pick


@numba.njit(cache=True)
def play_all(rooms, psi0, psi1, room_type, door, cost, spawn, target, draws, policy, N, horizon):
  """(E, 3) success, steps, decisions of every episode (roadmap.Episode's arrays with a leading E), one after
  another."""
  E, K = room_type.shape[0], rooms.shape[0]
  out = np.zeros((E, 3), np.int64)
  pos, neg = np.zeros((K, K), np.float32), np.zeros((K, K), np.float32)
  d, best, scratch = np.zeros(K, np.float32), np.zeros(K, np.float32), np.zeros((K, K), np.float32)
  bits = np.zeros(K, np.bool_)
  doors = np.zeros(room_type.shape[1], np.int64)
  for e in range(E):
    pos[:] = 0.0
    neg[:] = 0.0
    cell, t, seg_t, sub, decisions, need = spawn[e], 0, 0, target[e], 0, True
    bits[:] = False
    bits[room_type[e, cell]] = True
    success, steps = 0, horizon + 1
    for m in range(draws.shape[1]):
      if need:
        if decisions > 0:
          for i in range(K):
            for j in range(K):
              if i != j and bits[i] and bits[j]:
                pos[i, j] += 1.0
              elif i != j and bits[i] != bits[j]:
                neg[i, j] += 1.0
        if policy == BRM:
          sub = _plan(rooms, psi0, psi1, pos, neg, room_type[e, cell], target[e], d, best, scratch)
        else:
          sub = target[e]
        bits[:] = False
        bits[room_type[e, cell]] = True
        seg_t, decisions = 0, decisions + 1
      n, nxt = 0, -1
      for c in range(room_type.shape[1]):
        if door[e, cell, c]:
          doors[n] = c
          n += 1
          if nxt < 0 and room_type[e, c] == sub and policy != RANDOM:
            nxt = c
      if nxt < 0:
        nxt = doors[int(np.floor(draws[e, m] * np.float32(n)))]  # float32, as jaxnav
      t += cost[e, cell, nxt]
      seg_t += cost[e, cell, nxt]
      cell = nxt
      bits[room_type[e, cell]] = True
      if room_type[e, cell] == target[e] and t <= horizon:
        success, steps = 1, t
        break
      if t >= horizon:
        break
      need = seg_t >= N or room_type[e, cell] == sub
    out[e, 0], out[e, 1], out[e, 2] = success, steps, decisions
  return out
