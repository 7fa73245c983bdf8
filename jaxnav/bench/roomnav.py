"""`python -m jaxnav.bench roomnav`: BRM-guided RoomNav episodes per second at the graph level (the roadmap go-to
controller as the sub-policy), jaxnav's vmapped program against numpy looping over episodes and against the same
loop compiled by numba, each one process per core."""

import contextlib
import importlib.util
import time

import jax
import numpy as np

from jaxnav.bench import numpy_brm
from jaxnav.bench.timing import interleaved_rates, median_ratio
from jaxnav.bench.workers import Workers, pin
from jaxnav.spec import load_spec
from jaxnav.tasks.roomnav import brm, roadmap
from jaxnav.tasks.roomnav import prior as room_prior
from jaxnav.tasks.roomnav import trainer as room_trainer
from jaxnav.tasks.roomnav.config import RoomNavConfig


def numpy_episodes(model: brm.Model, episodes, policy: int, n: int, horizon: int) -> np.ndarray:
  """(E, 3) success, steps, decisions of each episode by the numpy peer (one after another)."""
  m = jax.tree_util.tree_map(np.asarray, model)
  e = jax.tree_util.tree_map(np.asarray, episodes)
  return np.array(
    [
      numpy_brm.play(
        m.rooms,
        m.psi0,
        m.psi1,
        e.room_type[i],
        e.door[i],
        e.cost[i],
        e.spawn[i],
        e.target[i],
        e.draws[i],
        policy,
        n,
        horizon,
      )
      for i in range(len(e.target))
    ]
  )


def numba_episodes(model: brm.Model, episodes, policy: int, n: int, horizon: int) -> np.ndarray:
  """(E, 3) success, steps, decisions of each episode by the numba peer (one compiled loop over them)."""
  from jaxnav.bench import numba_brm  # numba: the bench extra

  m = jax.tree_util.tree_map(np.asarray, model)
  e = jax.tree_util.tree_map(np.asarray, episodes)
  return numba_brm.play_all(
    m.rooms, m.psi0[()], m.psi1[()], e.room_type, e.door, e.cost, e.spawn, e.target, e.draws, policy, n, horizon
  )


def _peer(core: int, play, model, episodes, n: int, horizon: int):
  """A worker: pinned to one core, it plays its share of the episodes per order (once first: numba compiles)."""
  pin(core)
  play(model, jax.tree_util.tree_map(lambda x: x[:1], episodes), numpy_brm.BRM, n, horizon)

  def work(order) -> None:  # nothing sent back: the outcomes stay in the worker, out of the timed reply
    play(model, episodes, numpy_brm.BRM, n, horizon)

  return work


def run(args) -> dict:
  spec = load_spec(args.spec)
  cfg = RoomNavConfig(prior_houses=200)
  env = room_trainer.make_env(cfg, spec, args.horizon)
  crossings = roadmap.crossings_for(spec, args.horizon)
  k_eps, k_prior = jax.random.split(jax.random.key(0))
  make = jax.jit(
    lambda: (
      room_prior.learn_prior(cfg, spec, room_trainer.split_tasks(env, 0, cfg.prior_houses).layout, k_prior),
      jax.vmap(lambda p, k: roadmap.episode_of(spec, p, k, crossings))(
        room_trainer.split_tasks(env, cfg.unseen_seed, args.episodes), jax.random.split(k_eps, args.episodes)
      ),
    )
  )
  model, episodes = jax.block_until_ready(make())
  play = jax.jit(roadmap.make_play(args.horizon, spec.num_rooms))
  t = time.perf_counter()
  BRM, n, H = roadmap.BRM, args.exploration_steps, args.horizon
  ours = jax.block_until_ready(play(model, episodes, BRM, n))
  compile_s = time.perf_counter() - t

  # numpy's episodes are jaxnav's first ones, numba's all of them (in one share per process); both must reach the
  # same outcomes on them
  mine = np.stack([np.asarray(x) for x in ours], 1)
  share, quota = args.numpy_episodes, -(-args.episodes // args.processes)
  cut = lambda k, n: jax.tree_util.tree_map(lambda x: np.asarray(x[k * n : (k + 1) * n]), episodes)  # noqa: E731
  agree = float((numpy_episodes(model, cut(0, share), BRM, n, H) == mine[:share]).all(1).mean())
  print(f"identical outcomes: numpy peer {100 * agree:.1f} % of {share} episodes", flush=True)
  numpy_args = [(k, numpy_episodes, model, cut(k, share), n, H) for k in range(args.processes)]
  timed = [
    ("jaxnav", lambda: jax.block_until_ready(play(model, episodes, BRM, n)), args.episodes),
    ("numpy", lambda: numpy_peers.run("play"), share * args.processes),
  ]
  with contextlib.ExitStack() as stack:
    numpy_peers = stack.enter_context(Workers(_peer, numpy_args))
    if importlib.util.find_spec("numba") is None:
      agree_numba = None
      print("numba is not installed (pip install -e '.[bench]'): no numba column", flush=True)
    else:
      agree_numba = float((numba_episodes(model, episodes, BRM, n, H) == mine).all(1).mean())
      print(f"identical outcomes: numba peer {100 * agree_numba:.1f} % of {args.episodes} episodes", flush=True)
      numba_args = [(k, numba_episodes, model, cut(k, quota), n, H) for k in range(args.processes)]
      numba_peers = stack.enter_context(Workers(_peer, numba_args))
      timed.append(("numba", lambda: numba_peers.run("play"), args.episodes))
    rates = interleaved_rates(timed, args.rounds)
  med = {k: float(np.median(v)) for k, v in rates.items()}
  success = np.asarray(ours[0]).mean()
  ratio = median_ratio(rates["jaxnav"], rates["numpy"])
  ratio_numba = median_ratio(rates["jaxnav"], rates["numba"]) if "numba" in rates else None
  print(
    f"jaxnav {med['jaxnav']:,.0f} vs numpy {med['numpy']:,.0f} BRM-guided episodes/s (ratio {ratio:.1f})"
    + (f", vs numba {med['numba']:,.0f} (ratio_numba {ratio_numba:.2f})" if ratio_numba else "")
    + f"; success {success:.3f}",
    flush=True,
  )
  return {
    "jaxnav_episodes_per_s": round(med["jaxnav"]),
    "numpy_episodes_per_s": round(med["numpy"]),
    "numba_episodes_per_s": round(med["numba"]) if ratio_numba else None,
    "ratio": round(ratio, 2),
    "ratio_numba": round(ratio_numba, 3) if ratio_numba else None,
    "compile_s": round(compile_s, 2),
    "episodes": args.episodes,
    "numpy_episodes_per_process": share,
    "numpy_processes": args.processes,
    "horizon": args.horizon,
    "exploration_steps": args.exploration_steps,
    "identical_outcomes": agree,
    "identical_outcomes_numba": agree_numba,
    "numba_episodes_per_process": quota,
    "brm_success": round(float(success), 4),
    "rounds": args.rounds,
    "rates": {k: [round(r) for r in v] for k, v in rates.items()},
  }
