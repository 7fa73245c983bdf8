"""Probe: whole SAVN meta-updates on the study's workload (compile s, episodes/s); argv: horizon, Done bias, adapts."""

import dataclasses
import sys
import time
from functools import partial

import jax
import numpy as np

from jaxnav.envs.objnav import DONE
from jaxnav.spec import load_spec
from jaxnav.tasks.objnav import savn
from jaxnav.tasks.objnav.config import SavnConfig
from jaxnav.tasks.objnav.savn import adaptation
from jaxnav.tasks.objnav.trainer import episodic_tasks, make_env, make_net

H = int(sys.argv[1]) if len(sys.argv) > 1 else 100
bias = float(sys.argv[2]) if len(sys.argv) > 2 else -4.0
adapts = int(sys.argv[3]) if len(sys.argv) > 3 else 1
cfg = SavnConfig()
cfg = dataclasses.replace(
  cfg,
  agent=("savn",),
  envs=64,
  scenes=dataclasses.replace(cfg.scenes, pool=256, train_horizon=H),
  priors=dataclasses.replace(cfg.priors, prior_houses=256),
)
spec = load_spec(None)
env = make_env(cfg.scenes, spec, H)
net = make_net(cfg.network, cfg.priors, spec, env.num_actions, "plain")
a = adaptation(cfg, bool(adapts))
tasks = jax.jit(lambda: episodic_tasks(env, cfg))()
state = jax.jit(partial(savn.meta_init, cfg, net, a))(jax.random.key(0), tasks)
# done bias: long episodes
state = state._replace(
  params={
    **state.params,
    "net": {
      **state.params["net"],
      "policy": {**state.params["net"]["policy"], "b": state.params["net"]["policy"]["b"].at[:, DONE].set(bias)},
    },
  }
)
print("params per seed", sum(x.size for x in jax.tree_util.tree_leaves(state.params["net"])) // cfg.seeds)
t0 = time.perf_counter()
f = jax.jit(lambda s, t: savn.meta_run(cfg, env, net, a, s, 2, t)).lower(state, tasks).compile()
print("compile", time.perf_counter() - t0)
s2, c = f(state, tasks)
jax.block_until_ready(c)
for _ in range(3):
  t0 = time.perf_counter()
  s2, c = f(s2, tasks)
  jax.block_until_ready(c)
  dt = time.perf_counter() - t0
  print(
    f"2 updates {dt:.2f}s -> {2 * 64 / dt:.1f} episodes/s; length {np.asarray(c['length']).mean():.1f} "
    f"inner {np.asarray(c['inner_steps']).mean():.2f}"
  )
