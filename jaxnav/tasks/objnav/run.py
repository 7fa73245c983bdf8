"""`python -m jaxnav.train --task objnav`: uniformly random actions in the auto-resetting batched MJX env."""
import time

import jax
import numpy as np

from jaxnav.envs.objnav import ObjectNav
from jaxnav.render import save_map
from jaxnav.tasks.objnav.config import ObjNavConfig, validate
from jaxnav.workflow import Job, Task
from jaxnav.wrappers.autoreset import AutoReset, random_actions, rollout, task_params


def run_random(cfg: ObjNavConfig, job: Job):
  """Steps random actions until `episodes` episodes have ended: (summary, output files)."""
  spec = job.spec
  env = ObjectNav(spec, spec.ruleset(cfg.ruleset))
  auto = AutoReset(env)
  k_init, key = jax.random.split(jax.random.key(job.run.seed))
  obs, vstate, pool = jax.jit(auto.init, static_argnums=(1, 2))(k_init, cfg.envs, cfg.pool)
  params = task_params(pool, vstate.task)
  act = random_actions(env.num_actions)
  chunk = jax.jit(lambda obs, vstate, key: rollout(auto, key, obs, vstate, pool, cfg.chunk, act))

  successes, lengths, steps = [], [], 0
  t0 = time.perf_counter()
  while len(lengths) < cfg.episodes:
    key, k = jax.random.split(key)
    (obs, vstate), (done, success, length, _) = chunk(obs, vstate, k)
    done, success, length = map(np.asarray, (done, success, length))
    successes += success[done].tolist()
    lengths += length[done].tolist()
    steps += done.size
    rate = steps / (time.perf_counter() - t0)
    print(f"\r[{min(len(lengths), cfg.episodes)}/{cfg.episodes} episodes] {rate:,.0f} env steps/s, "
          f"success {np.mean(successes) if successes else 0:.3f}", end="", flush=True)
  print()
  maps = min(cfg.maps, cfg.envs)
  for i in range(maps):
    one = jax.tree_util.tree_map(lambda x: x[i], params)
    save_map(spec, one.layout, one.geoms, job.out / f"house_{i}.png",
             title=f"house {i} (target: {spec.target_names[int(one.target)]})")
  successes, lengths = np.array(successes[:cfg.episodes]), np.array(lengths[:cfg.episodes])
  wall = time.perf_counter() - t0
  summary = {"task": "objnav", "agent": "random", "episodes": int(len(lengths)),
             "success_mean": float(successes.mean()), "success_std": float(successes.std()),
             "steps_mean": float(lengths.mean()), "steps_std": float(lengths.std()),
             "env_steps": int(steps), "wall_s": round(wall, 2), "env_steps_per_s": round(steps / wall)}
  print(f"success {summary['success_mean']:.3f} ± {summary['success_std']:.3f} over {summary['episodes']} episodes,"
        f" {summary['steps_mean']:.1f} steps on average")
  return summary, ["house_*.png"] if maps else []


RANDOM = Task(ObjNavConfig, validate, run_random, agents=("random",))
