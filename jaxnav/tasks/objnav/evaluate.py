"""Scoring objnav agents: fixed episodes per split played in MJX by the trained policy (greedy and sampled) and the
random policy, success and SPL (Anderson et al. 2018) with confidence intervals, per target room type; the same
episodes replayed on the MuJoCo C twin."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import mujoco_c
from jaxnav.envs.objnav import DONE, EnvParams, ObjectNav
from jaxnav.splits import optimal_distance, optimal_steps
from jaxnav.stats import mean_ci

MODES = ("greedy", "sampled", "random")  # how actions are chosen: argmax, sampled from π, uniform


class Episodes(NamedTuple):
  """Outcomes of E episodes (per seed: (S, E) leaves; path (S, H, E, 2))."""

  success: jax.Array  # bool
  steps: jax.Array  # int32, env steps taken
  metres: jax.Array  # driven
  done_at: jax.Array  # (.., 2) where Done was called (NaN if never)
  path: jax.Array  # (H, E, 2) positions after each step (NaN once finished)


def play(env: ObjectNav, net, tasks: EnvParams, key, params, mode) -> Episodes:
  """Each of the E tasks played once from its spawn for the env's horizon, actions chosen by `mode` (an index
  into MODES: an array, so every mode runs the same compiled program). One seed (vmap over params for several)."""
  n = jax.tree_util.tree_leaves(tasks)[0].shape[0]
  horizon, num_actions = env.spec.actions["max_steps"], env.num_actions
  obs, state = jax.vmap(env.reset)(jax.random.split(key, n), tasks)
  start = tasks.layout.spawn[:, :2]

  def step(c, k):
    obs, state, core, prev, alive, pose, metres, success, steps, done_at = c
    core, logits, _ = net.apply(params, core, obs, prev)
    logits = jnp.where(mode == 2, 0.0, logits)  # random: uniform
    action = jnp.where(mode == 0, jnp.argmax(logits, -1), jax.random.categorical(k, logits))
    obs, state, _, done, info = jax.vmap(env.step)(jax.random.split(k, n), state, action, tasks)
    here = info["pose"][:, :2]
    metres = metres + jnp.where(alive, jnp.linalg.norm(here - pose, axis=-1), 0.0)
    success = success | (alive & info["success"])
    steps = jnp.where(alive, info["steps"], steps)
    done_at = jnp.where((alive & (action == DONE))[:, None], pose, done_at)
    path = jnp.where(alive[:, None], here, jnp.nan)
    return (obs, state, core, action, alive & ~done, here, metres, success, steps, done_at), path

  c0 = (
    obs,
    state,
    net.initial_carry((n,)),
    jnp.full(n, num_actions),
    jnp.ones(n, bool),
    start,
    jnp.zeros(n),
    jnp.zeros(n, bool),
    jnp.zeros(n, jnp.int32),
    jnp.full((n, 2), jnp.nan),
  )
  c, path = jax.lax.scan(step, c0, jax.random.split(key, horizon))
  return Episodes(c[7], c[8], c[6], c[9], path)


def episode_facts(env: ObjectNav, tasks: EnvParams) -> dict:
  """Per task: optimal metres and (moves-only) steps, and the type of the room holding the target."""
  spec = env.spec
  metres = jax.vmap(lambda p: optimal_distance(spec, p))(tasks)
  rows, cols = spec.grid

  def room(p):
    slot = jnp.argmax(p.layout.target_class == p.target)
    xy = p.layout.target_pos[slot]
    col = jnp.clip(jnp.floor(xy[0] / spec.cell_size), 0, cols - 1).astype(jnp.int32)
    row = jnp.clip(jnp.floor(xy[1] / spec.cell_size), 0, rows - 1).astype(jnp.int32)
    return p.layout.room_type[row * cols + col]

  metres = np.asarray(metres)
  return {
    "optimal_metres": metres,
    "optimal_steps": optimal_steps(spec, metres),
    "room": np.asarray(jax.vmap(room)(tasks)),
  }


def spl(episodes: Episodes, optimal_metres) -> np.ndarray:
  """(S, E) success weighted by optimal / max(optimal, driven)."""
  best = np.asarray(optimal_metres)[None]
  return np.asarray(episodes.success) * best / np.maximum(np.maximum(best, np.asarray(episodes.metres)), 1e-6)


def score(episodes: Episodes, facts: dict) -> dict:
  """{success, spl, success_l5, spl_l5, each `_ci`}: the l5 fields over episodes whose optimal path is ≥ 5 steps."""
  success, weighted = np.asarray(episodes.success, float), spl(episodes, facts["optimal_metres"])
  long = facts["optimal_steps"] >= 5
  out = {}
  for name, values in (
    ("success", success),
    ("spl", weighted),
    ("success_l5", success[:, long]),
    ("spl_l5", weighted[:, long]),
  ):
    out[name], out[f"{name}_ci"] = mean_ci(values)
  return out


def by_room(episodes: Episodes, facts: dict, room_names) -> dict:
  """{room type: {success, spl, episodes}} by the room that holds the target (distil-adapt Table 4)."""
  success, weighted = np.asarray(episodes.success, float), spl(episodes, facts["optimal_metres"])
  out = {}
  for k, name in enumerate(room_names):
    mine = facts["room"] == k
    if mine.any():
      out[name] = {
        "success": float(success[:, mine].mean()),
        "spl": float(weighted[:, mine].mean()),
        "episodes": int(mine.sum()),
      }
  return out


def c_twin(env: ObjectNav, net, params, tasks: EnvParams) -> Episodes:
  """The greedy policy of every seed (params (S, ...)) on the MuJoCo C twin of each task (exported scene, the
  C physics and mj_multiRay scan), stepped together: a jitted policy call per step over all S × E envs."""
  host = jax.tree_util.tree_map(np.asarray, tasks)
  n = host.target.shape[0]
  seeds = jax.tree_util.tree_leaves(params)[0].shape[0]
  scenes = [mujoco_c.export_scene(env.spec, host, i) for i in range(n)]
  obs = mujoco_c.batch_observation(env.spec, seeds * n)
  envs = mujoco_c.lean_envs(env.spec, [scenes[i % n] for i in range(seeds * n)], obs)
  for e in envs:
    e.restart()
  target = jnp.asarray(np.tile(host.target, (seeds, 1)))
  act = jax.jit(jax.vmap(lambda p, core, o, prev: net.apply(p, core, o, prev)[:2]))
  core = jax.vmap(lambda _: net.initial_carry((n,)))(jnp.arange(seeds))
  horizon, num_actions = env.spec.actions["max_steps"], env.num_actions
  prev = np.full((seeds, n), num_actions)
  alive = np.ones(seeds * n, bool)
  success, steps, metres = np.zeros(seeds * n, bool), np.zeros(seeds * n, np.int32), np.zeros(seeds * n)
  done_at = np.full((seeds * n, 2), np.nan)
  path = np.full((horizon, seeds * n, 2), np.nan)
  for t in range(horizon):
    if not alive.any():
      break
    batch = {k: jnp.asarray(v.reshape((seeds, n) + v.shape[1:])) for k, v in obs.items()}
    core, logits = act(params, core, {**batch, "target": target}, jnp.asarray(prev))
    actions = np.asarray(jnp.argmax(logits, -1)).reshape(-1)
    for i in np.flatnonzero(alive):
      e = envs[i]
      before = e.scene.data.qpos[:2].copy()
      _, terminated, truncated, ok = e.transition(int(actions[i]))
      e.observe()
      here = e.scene.data.qpos[:2]
      metres[i] += np.linalg.norm(here - before)
      path[t, i] = here
      steps[i], success[i] = t + 1, ok
      if actions[i] == DONE:
        done_at[i] = before
      alive[i] = not (terminated or truncated)
    prev = actions.reshape(seeds, n)
  shape = lambda x: x.reshape((seeds, n) + x.shape[1:])  # noqa: E731
  return Episodes(
    shape(success),
    shape(steps),
    shape(metres),
    shape(done_at),
    path.reshape(horizon, seeds, n, 2).transpose(1, 0, 2, 3),
  )


def make_play(env: ObjectNav, net):
  """jit(play_all(params (S, ...), tasks (E,), keys (S,), mode)) -> Episodes (S, ...)."""

  def play_all(params, tasks, keys, mode):
    return jax.vmap(lambda p, k: play(env, net, tasks, k, p, mode))(params, keys)

  return jax.jit(play_all)
