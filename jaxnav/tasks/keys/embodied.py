"""The keys task embodied: the MJX robot drives along the roadmap to each pose a policy picks, until it finds the
target.

Graph-level success counts picks; here the same pick sequence is executed by the physics robot of the scenes
(contacts, velocity actuators, the go-to-pose controller), giving metres travelled and SPL
(success weighted by optimal path length over the path actually driven, Anderson et al. 2018).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav import semantics
from jaxnav import world as world_lib
from jaxnav.layout import make_grid, sample_layout, spawn_distance
from jaxnav.spec import SceneSpec
from jaxnav.splits import held_out
from jaxnav.tasks.keys import env, policy
from jaxnav.tasks.keys.config import KeysConfig
from jaxnav.tasks.keys.trainer import agent_rules

REACHED = 0.15  # m: a waypoint counts as reached this close to its node


def next_hop(adj: jax.Array, dist: jax.Array, here: jax.Array, goal: jax.Array) -> jax.Array:
  """The roadmap neighbour of node `here` on a shortest path to node `goal` (`goal` itself once there)."""
  via = jnp.where(adj[here], dist[here] + dist[:, goal], jnp.inf)  # (N,) path lengths through each neighbour
  return jnp.where(here == goal, goal, jnp.argmin(via))


class Drive(NamedTuple):
  """execute's carry: the MJX data, the picks reached, the node the robot is at and the one it drives to, metres
  driven, and whether it has reached its last pick."""

  data: object
  k: jax.Array  # () int32
  here: jax.Array  # () int32 node
  waypoint: jax.Array  # () int32 node
  metres: jax.Array  # () float32
  done: jax.Array  # () bool


def execute(
  world: world_lib.World, layout, geoms, picks: jax.Array, steps: jax.Array, goal_node: jax.Array, max_env_steps: int
):
  """Drives from the spawn through the first `steps` picked pose nodes. Returns (reached all, metres driven,
  optimal metres from the spawn to the goal pose)."""
  grid = make_grid(world.spec)
  node_pos = jnp.asarray(grid.node_pos, jnp.float32)
  adj, dist = layout.node_adj, layout.node_dist
  start = layout.spawn_cell  # room centres are the first roadmap nodes: the spawn's room centre is the way in

  def body(carry: Drive, _):
    data, k, here, waypoint, metres, done = carry
    pose = data.qpos[:3]
    at_waypoint = jnp.linalg.norm(pose[:2] - node_pos[waypoint]) < REACHED
    here = jnp.where(at_waypoint, waypoint, here)
    k = k + (at_waypoint & (waypoint == picks[k])).astype(jnp.int32)  # arrived at pick k
    done = done | (k >= steps)
    waypoint = jnp.where(at_waypoint, next_hop(adj, dist, here, picks[jnp.minimum(k, steps - 1)]), waypoint)
    goal = jnp.concatenate([node_pos[waypoint], pose[2:3]])
    new = world_lib.drive(world, geoms, data, goal)
    new = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), data, new)
    metres = metres + jnp.linalg.norm(new.qpos[:2] - data.qpos[:2])
    return Drive(new, k, here, waypoint, metres, done), None

  data = world_lib.reset_data(world, layout.spawn)
  carry = Drive(data, jnp.int32(0), start, start, jnp.float32(0.0), jnp.bool_(False))
  end, _ = jax.lax.scan(body, carry, None, length=max_env_steps)
  optimal = spawn_distance(layout, grid)[goal_node]
  return end.done, end.metres, optimal


def make_embodied(spec: SceneSpec, logits_fn, max_env_steps: int = 600):
  """embodied(key, params, rules, targets) -> per-episode dict for one new house under placement model `rules`.

  `logits_fn(params, task)` is the policy; `targets` (T,) bool the split's classes. Vmap over episodes/agents.
  """
  world = world_lib.make_world(spec)
  n_pose = make_grid(spec).num_nodes

  def embodied(key, params, rules, targets):
    k_layout, k_pick = jax.random.split(key)
    layout = sample_layout(k_layout, spec, rules, geodesic=True, first_targets=targets)
    task = env.make_task(layout, 0, rules)
    picks, _, _, success, steps = env.rollout(k_pick, logits_fn(params, task), task)
    goal_node = jnp.argmax(task.goal[:n_pose])
    reached, metres, optimal = execute(
      world, layout, world_lib.layout_geoms(spec, layout), picks, steps, goal_node, max_env_steps
    )
    found = success & reached
    spl = jnp.where(found, optimal / jnp.maximum(metres, optimal), 0.0)
    return {
      "graph_success": success,
      "success": found,
      "steps": steps,
      "path_m": metres,
      "optimal_m": optimal,
      "spl": spl,
      "reached": reached,
    }

  return embodied


def evaluate(cfg: KeysConfig, spec: SceneSpec, trained: dict, key: jax.Array) -> dict:
  """{policy: metrics} of random, oracle and every trained parameter set {name: (A, ...) params} on unseen
  houses: the first `cfg.embodied_agents` agents × `cfg.embodied_episodes` episodes each, one compilation."""
  furniture_vec, target_vec = map(jnp.asarray, semantics.class_vectors(spec))

  def logits_fn(params_and_kind, task):
    params, kind = params_and_kind  # 0: random, 1: oracle, 2: the GCN with these parameters
    return jnp.select(
      [kind == 0, kind == 1],
      [env.random_logits(task), env.oracle_logits(task)],
      policy.logits(params, task, furniture_vec, target_vec),
    )

  embodied = make_embodied(spec, logits_fn)
  n = min(cfg.embodied_agents, cfg.agents)
  rules = agent_rules(spec, cfg)[:n]
  targets = jnp.asarray(~held_out(spec, cfg.splits.held_out_targets, 1))
  per_agent = jax.jit(
    jax.vmap(
      lambda k, p, r, kind: jax.vmap(lambda e: embodied(e, (p, kind), r, targets))(
        jax.random.split(k, cfg.embodied_episodes)
      ),
      in_axes=(0, 0, 0, None),
    )
  )
  agent_keys = jax.random.split(key, n)  # every policy meets the same houses, targets and spawns
  first = jax.tree_util.tree_map(lambda x: x[:n], next(iter(trained.values())))
  runs = {"random": (first, 0), "oracle": (first, 1)}
  runs.update({name: (jax.tree_util.tree_map(lambda x: x[:n], p), 2) for name, p in trained.items()})
  out = {}
  for name, (params, kind) in runs.items():
    m = jax.tree_util.tree_map(
      lambda x: jnp.asarray(x, jnp.float32).ravel(), per_agent(agent_keys, params, rules, kind)
    )
    found = m["success"] > 0
    out[name] = {
      "episodes": int(m["success"].size),
      "graph_success_mean": float(m["graph_success"].mean()),
      "success_mean": float(m["success"].mean()),
      "spl_mean": float(m["spl"].mean()),
      "spl_std": float(m["spl"].std()),
      "path_m_mean": float(m["path_m"][found].mean()) if found.any() else None,
      "optimal_m_mean": float(m["optimal_m"].mean()),
    }
  return out
