"""`python -m jaxnav.bench roomnav`: BRM-guided RoomNav episodes per second at the graph level (the roadmap go-to
controller as the sub-policy), jaxnav's vmapped program against numpy looping over episodes, one process per core."""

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


def _peer(core: int, model, episodes, n: int, horizon: int):
  """A worker: pinned to one core, it plays its share of the episodes per order."""
  pin(core)
  return lambda order: numpy_episodes(model, episodes, numpy_brm.BRM, n, horizon)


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
  ours = jax.block_until_ready(play(model, episodes, roadmap.BRM, args.exploration_steps))
  compile_s = time.perf_counter() - t

  # the peer's episodes are jaxnav's first ones; it must reach the same outcomes on them
  share = args.numpy_episodes
  parts = [
    jax.tree_util.tree_map(lambda x: np.asarray(x[k * share : (k + 1) * share]), episodes)
    for k in range(args.processes)
  ]
  check = numpy_episodes(model, parts[0], numpy_brm.BRM, args.exploration_steps, args.horizon)
  mine = np.stack([np.asarray(x[:share]) for x in ours], 1)
  agree = float((check == mine).all(1).mean())
  print(f"numpy peer vs jaxnav on the same {share} episodes: identical outcomes in {100 * agree:.1f} %", flush=True)
  with Workers(
    _peer, [(k, model, parts[k], args.exploration_steps, args.horizon) for k in range(args.processes)]
  ) as peers:
    rates = interleaved_rates(
      [
        (
          "jaxnav",
          lambda: jax.block_until_ready(play(model, episodes, roadmap.BRM, args.exploration_steps)),
          args.episodes,
        ),
        ("numpy", lambda: peers.run("play"), share * args.processes),
      ],
      args.rounds,
    )
  med = {k: float(np.median(v)) for k, v in rates.items()}
  success = np.asarray(ours[0]).mean()
  print(
    f"jaxnav {med['jaxnav']:,.0f} vs numpy {med['numpy']:,.0f} BRM-guided episodes/s "
    f"(ratio {median_ratio(rates['jaxnav'], rates['numpy']):.1f}); success {success:.3f}",
    flush=True,
  )
  return {
    "jaxnav_episodes_per_s": round(med["jaxnav"]),
    "numpy_episodes_per_s": round(med["numpy"]),
    "ratio": round(median_ratio(rates["jaxnav"], rates["numpy"]), 2),
    "compile_s": round(compile_s, 2),
    "episodes": args.episodes,
    "numpy_episodes_per_process": share,
    "numpy_processes": args.processes,
    "horizon": args.horizon,
    "exploration_steps": args.exploration_steps,
    "identical_outcomes": agree,
    "brm_success": round(float(success), 4),
    "rounds": args.rounds,
    "rates": {k: [round(r) for r in v] for k, v in rates.items()},
  }
