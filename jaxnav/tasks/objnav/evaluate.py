"""Scoring objnav agents: fixed episodes per split played in MJX by the trained policy (greedy and sampled) and the
random policy; the field's ObjectNav metrics (Anderson et al. 2018, Batra et al. 2020) with confidence intervals:
success, SPL and Soft-SPL to the nearest success viewpoint, distance to success at the end, false stops, episode
length, success by distance and by target room type; the same episodes replayed on the MuJoCo C twin."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import mujoco_c
from jaxnav.envs.objnav import DONE, EnvParams, ObjectNav
from jaxnav.geodesic import cell_of, success_distance
from jaxnav.splits import optimal_steps
from jaxnav.stats import mean_ci
from jaxnav.wrappers.episode import Record, record_start, record_step
from jaxnav.wrappers.episode import spl as episode_spl

MODES = ("greedy", "sampled", "random")  # how actions are chosen: argmax, sampled from π, uniform


class Episodes(NamedTuple):
  """Outcomes of E episodes (per seed: (S, E) leaves; path (S, H, E, 3))."""

  success: jax.Array  # bool
  steps: jax.Array  # int32, env steps taken
  metres: jax.Array  # driven
  done_at: jax.Array  # (.., 2) where Done was called (NaN if never)
  path: jax.Array  # (H, E, 3) poses (x, y, yaw) after each step, NaN once finished (SAVN's: (H, E, 2) positions)
  to_success: jax.Array = None  # metres from the final position to the nearest success viewpoint (scoring only)
  inner_steps: jax.Array = None  # int32, the SAVN inner steps an adapting episode took (None: it does not adapt)
  changed: jax.Array = None  # bool: adaptation changed a greedy action of the episode (savn.changed_actions)


class Playing(NamedTuple):
  """play's carry: the envs, the network's core and last action, and the episodes' record."""

  obs: dict
  state: object
  core: object
  prev: jax.Array  # (E,) the last action (num_actions before the first)
  record: Record


def end_distance(env: ObjectNav, tasks: EnvParams, final) -> jax.Array:
  """(E,) metres from each episode's final position (E, 2) to its nearest success viewpoint."""
  return jax.vmap(lambda p, xy: success_distance(env.spec, p, xy))(tasks, final)


def play(env: ObjectNav, net, tasks: EnvParams, key, params, mode) -> Episodes:
  """Each of the E tasks played once from its spawn for the env's horizon, actions chosen by `mode` (an index
  into MODES: an array, so every mode runs the same compiled program). One seed (vmap over params for several)."""
  n = jax.tree_util.tree_leaves(tasks)[0].shape[0]
  horizon, num_actions = env.spec.actions["max_steps"], env.num_actions
  obs, state = jax.vmap(env.reset)(jax.random.split(key, n), tasks)

  def step(c: Playing, k):
    core, logits, _ = net.apply(params, c.core, c.obs, c.prev)
    logits = jnp.where(mode == 2, 0.0, logits)  # random: uniform
    action = jnp.where(mode == 0, jnp.argmax(logits, -1), jax.random.categorical(k, logits))
    obs, state, _, done, info = jax.vmap(env.step)(jax.random.split(k, n), c.state, action, tasks)
    path = jnp.where(c.record.alive[:, None], info["pose"], jnp.nan)  # the heading too: videos draw the rays from it
    return Playing(obs, state, core, action, record_step(c.record, info, done, action == DONE)), path

  c0 = Playing(obs, state, net.initial_carry((n,)), jnp.full(n, num_actions), record_start(tasks.layout.spawn[:, :2]))
  c, path = jax.lax.scan(step, c0, jax.random.split(key, horizon))
  r = c.record
  return Episodes(r.success, r.steps, r.metres, r.done_at, path, end_distance(env, tasks, r.position))


def episode_facts(env: ObjectNav, tasks: EnvParams) -> dict:
  """Per task: the metres and moves from the spawn to the nearest success viewpoint, and the type of the room
  holding the target."""
  spec = env.spec
  metres = end_distance(env, tasks, tasks.layout.spawn[:, :2])

  def room(p):
    slot = jnp.argmax(p.layout.target_class == p.target)
    return p.layout.room_type[cell_of(spec, p.layout.target_pos[slot])]

  metres = np.asarray(metres)
  return {
    "optimal_metres": metres,
    "optimal_steps": optimal_steps(spec, metres),
    "room": np.asarray(jax.vmap(room)(tasks)),
  }


def spl(episodes: Episodes, optimal_metres) -> np.ndarray:
  """(S, E) success weighted by optimal / max(optimal, driven), optimal the metres to the nearest success viewpoint
  (Anderson et al. 2018; the training curves' wrappers.episode.spl)."""
  return np.asarray(episode_spl(episodes.success, np.asarray(optimal_metres)[None], episodes.metres))


def soft_spl(episodes: Episodes, optimal_metres) -> np.ndarray:
  """(S, E) Habitat's Soft-SPL: SPL with the progress made, max(0, 1 − end distance / start distance), in place of
  success."""
  start, end = np.asarray(optimal_metres)[None], np.asarray(episodes.to_success)
  progress = np.clip(1 - end / np.maximum(start, 1e-6), 0, 1)
  return progress * start / np.maximum(np.maximum(start, np.asarray(episodes.metres)), 1e-6)


# Bins of the moves to success (Batra et al. 2020 report success against distance).
DISTANCE_BINS = ((0, 5), (5, 10), (10, 20), (20, None))


def distance_bins(moves) -> dict:
  """{"a-b": (E,) bool} the episodes of each DISTANCE_BINS bin, by their moves to success (E,)."""
  moves = np.asarray(moves, float)
  return {
    (f"{lo}-{hi - 1}" if hi is not None else f"{lo}+"): (moves >= lo) & (moves < (np.inf if hi is None else hi))
    for lo, hi in DISTANCE_BINS
  }


def score(episodes: Episodes, facts: dict) -> dict:
  """{success, spl, soft_spl, success_l5, spl_l5, to_success, false_stop, length, each with `_ci`; by_distance}:
  the l5 fields over episodes whose nearest success viewpoint is ≥ 5 moves away; to_success the metres left to it
  at the end; false_stop the share of episodes that called Done without success; length the env steps taken;
  by_distance {"a-b" moves: {success, success_ci, episodes}} per DISTANCE_BINS; per_seed {success, spl}: each
  seed's mean over the episodes (what the intervals are computed from); for an adapting player also
  inner_steps (per episode) and changed (the share of episodes whose greedy actions adaptation changed)."""
  success, weighted = np.asarray(episodes.success, float), spl(episodes, facts["optimal_metres"])
  called = ~np.isnan(np.asarray(episodes.done_at)[..., 0])
  moves = facts["optimal_steps"]
  long = moves >= 5
  out = {}
  for name, values in (
    ("success", success),
    ("spl", weighted),
    ("soft_spl", soft_spl(episodes, facts["optimal_metres"])),
    ("success_l5", success[:, long]),
    ("spl_l5", weighted[:, long]),
    ("to_success", np.asarray(episodes.to_success, float)),
    ("false_stop", (called & ~np.asarray(episodes.success)).astype(float)),
    ("length", np.asarray(episodes.steps, float)),
    *(
      [("inner_steps", np.asarray(episodes.inner_steps, float)), ("changed", np.asarray(episodes.changed, float))]
      if episodes.inner_steps is not None
      else []
    ),
  ):
    out[name], out[f"{name}_ci"] = mean_ci(values)
  out["per_seed"] = {k: [round(float(x), 4) for x in v.mean(1)] for k, v in (("success", success), ("spl", weighted))}
  out["by_distance"] = {}
  for name, mine in distance_bins(moves).items():
    if mine.any():
      mean, ci = mean_ci(success[:, mine])
      out["by_distance"][name] = {"success": mean, "success_ci": ci, "episodes": int(mine.sum())}
  return out


def distance_summary(facts: dict, found: np.ndarray) -> dict:
  """A split's moves to success from the spawn: the least, quantiles, the count per DISTANCE_BINS, and how many
  episodes kept an unsearched task (no draw qualified)."""
  moves = np.asarray(facts["optimal_steps"], float)
  bins = {name: int(mine.sum()) for name, mine in distance_bins(moves).items()}
  q = np.quantile(moves, [0.05, 0.5, 0.95])
  return {
    "episodes": int(moves.size),
    "moves_min": float(moves.min()),
    "moves_p5_p50_p95": [float(x) for x in q],
    "by_distance": bins,
    "not_navigable": int((~found).sum()),
  }


def distance_line(d: dict) -> str:
  """One line of distance_summary for the log."""
  p5, p50, p95 = d["moves_p5_p50_p95"]
  bins = ", ".join(f"{k}: {v}" for k, v in d["by_distance"].items())
  return f"{d['episodes']} episodes, moves to success p5/p50/p95 {p5:.0f}/{p50:.0f}/{p95:.0f} ({bins})" + (
    f"; {d['not_navigable']} without a task that needs a search" if d["not_navigable"] else ""
  )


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
  final = np.tile(host.layout.spawn[:, :2], (seeds, 1))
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
      path[t, i] = final[i] = here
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
    np.asarray(jax.vmap(lambda f: end_distance(env, tasks, f))(jnp.asarray(shape(final), jnp.float32))),
  )


def make_play(env: ObjectNav, net):
  """jit(play_all(params (S, ...), tasks (E,), keys (S,), mode)) -> Episodes (S, ...)."""

  def play_all(params, tasks, keys, mode):
    return jax.vmap(lambda p, k: play(env, net, tasks, k, p, mode))(params, keys)

  return jax.jit(play_all)
