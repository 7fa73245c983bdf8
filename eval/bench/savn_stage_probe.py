"""Probe: the SAVN update's stages (play, replay + backward, replay forward) in ms, with and without adaptation."""

import dataclasses
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.envs.objnav import DONE
from jaxnav.spec import load_spec
from jaxnav.tasks.objnav import savn
from jaxnav.tasks.objnav.config import SavnConfig
from jaxnav.tasks.objnav.savn import adaptation
from jaxnav.tasks.objnav.trainer import episodic_tasks, make_env, make_net
from jaxnav.wrappers.autoreset import task_params

H = 100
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
tasks = jax.jit(lambda: episodic_tasks(env, cfg))()


def timeit(name, f, *a):
  jax.block_until_ready(f(*a))
  ts = []
  for _ in range(3):
    t0 = time.perf_counter()
    jax.block_until_ready(f(*a))
    ts.append(time.perf_counter() - t0)
  print(f"{name}: {min(ts)*1000:.0f} ms")


for adapts in (0, 1):
  a = adaptation(cfg, bool(adapts))
  state = jax.jit(partial(savn.meta_init, cfg, net, a))(jax.random.key(0), tasks)
  p = jax.tree_util.tree_map(lambda x: x[0], state.params)
  p["net"]["policy"]["b"] = p["net"]["policy"]["b"].at[DONE].set(-4.0)
  pool = tasks.pool
  idx = jnp.arange(64)
  obs, es = jax.tree_util.tree_map(lambda x: x[idx], (pool.obs, pool.state))
  tp = task_params(pool, idx)
  playf = jax.jit(lambda p, k: savn.play(env, net, a, p["net"], p["loss"], tp, obs, es, k, 1, H)[0])
  timeit(f"play adapts={adapts}", playf, p, jax.random.key(1))
  steps = playf(p, jax.random.key(1))
  print("len", np.asarray(steps.alive.sum(1)).mean())
  gradf = jax.jit(jax.grad(lambda p, steps: savn.meta_loss(net, a, p, steps, cfg.learning)[0]))
  timeit(f"replay+grad adapts={adapts}", gradf, p, steps)
  fwd = jax.jit(lambda p, steps: savn.replay(net, a, p["net"], p["loss"], steps))
  timeit(f"replay fwd adapts={adapts}", fwd, p, steps)
