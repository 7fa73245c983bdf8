"""Chunked training on the host: one jitted chunk of updates at a time, with progress, checkpoints every N updates
and on SIGINT/SIGTERM, and a NaN/inf guard.

An interrupted and resumed run executes the same chunks (the same compiled programs on the same states) as an
uninterrupted one, so it ends bitwise identical.
"""

import contextlib
import signal
import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import devices

NONFINITE_EXIT = 3  # exit status of a run stopped by the NaN/inf guard (2 is bad input)


class LearnerState(NamedTuple):
  """Every seed's learner state (leading axis S) between chunks of updates, what a resumable checkpoint holds (the
  episodic learners': SAVN's and text-MAML's meta-training, roomnav's controller)."""

  params: dict
  opt_state: dict
  key: jax.Array
  update: jax.Array  # () int32, updates done (one count shared by the seeds)


SEED_AXES = LearnerState(0, 0, 0, None)  # its vmap axes: every leaf per seed but the shared update count


class Learner(NamedTuple):
  """A study's training as pure functions, what workflow.resumable drives: init(key, *args) -> state (its
  `update` counts the updates done); run(state, n, *args) -> (state, curves {name: (S, n)}) with n static."""

  init: Callable
  run: Callable


def seed_updates(update, state, n: int, args=(), in_axes=(), axes=SEED_AXES, axis_name=None, in_turn=False):
  """The next `n` updates of every seed (n static): a scan of update(state, *args) -> (state, curves) for every
  seed (`axes` of the state, `in_axes` of the `args`), the shared update count advanced once: (state, curves
  {name: (S, n)}). The seeds are vmapped, or with `in_turn` run one after another in the same program
  (`lax.map`): for learners whose own batch already fills the cores, where a vmap only turns every matmul into a
  slower batched one (objnav's PPO, 128 envs per seed: 1.5x faster for one seed, 1.2x for six;
  eval/bench/README.md)."""

  def seed(s, *a):
    return jax.lax.scan(lambda st, _: update(st, *a), s, None, length=n)

  if not in_turn:
    state, curves = jax.vmap(seed, (axes, *in_axes), (axes, 0), axis_name=axis_name)(state, *args)
    return state._replace(update=state.update + n), curves
  if axis_name is not None or any(ax not in (0, None) for ax in (*axes, *in_axes)):
    raise ValueError("in_turn maps over a leading seed axis (axes and in_axes 0 or None), with no axis_name")
  mapped = [i for i, ax in enumerate(axes) if ax == 0]  # the state's per-seed fields
  per_arg = [i for i, ax in enumerate(in_axes) if ax == 0]

  def one(xs):
    fields, own = xs
    s = state._replace(**{state._fields[i]: f for i, f in zip(mapped, fields)})
    a = list(args)
    for i, x in zip(per_arg, own):
      a[i] = x
    s, curves = seed(s, *a)
    return [s[i] for i in mapped], curves

  fields, curves = jax.lax.map(one, ([state[i] for i in mapped], [args[i] for i in per_arg]))
  state = state._replace(**{state._fields[i]: f for i, f in zip(mapped, fields)})
  return state._replace(update=state.update + n), curves


class Stopped(Exception):
  """Training stopped before its last update, its state checkpointed; `code` is the process's exit status."""

  def __init__(self, message: str, code: int):
    super().__init__(message)
    self.code = code


@contextlib.contextmanager
def stop_signals():
  """Yields a list that SIGINT/SIGTERM append their number to, so `fit` stops at the end of its current (or
  next) chunk; a second signal interrupts at once. Off the main thread (no handlers there) it stays empty."""
  stop, previous = [], {}

  def handler(signum, frame):
    if stop:
      raise KeyboardInterrupt
    stop.append(signum)
    print(
      f"\n{signal.Signals(signum).name}: checkpointing at the end of this chunk (again to stop at once)", flush=True
    )

  try:
    for sig in (signal.SIGINT, signal.SIGTERM):
      previous[sig] = signal.signal(sig, handler)
  except ValueError:
    pass
  try:
    yield stop
  finally:
    for sig, old in previous.items():
      signal.signal(sig, old)


@jax.jit
def _all_finite(tree) -> jax.Array:
  leaves = [x for x in jax.tree_util.tree_leaves(tree) if jnp.issubdtype(x.dtype, jnp.inexact)]
  return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))


def fit(
  run,
  state,
  curves: dict,
  *,
  total: int,
  chunk: int,
  checkpoint_every: int,
  save,
  log,
  sharding=None,
  stop=(),
  programs=None,
  args=(),
):
  """Runs `run(state, n, *args) -> (state, {name: (A, n)})` from `state.update` to `total` in chunks of `chunk`
  updates; `args` (e.g. a task pool) are inputs every chunk reads and none changes, so no checkpoint holds them.

  `curves` ({name: (A, total)} numpy, NaN where not run yet) is filled in place.
  `save(state, curves, timing)` writes a resumable checkpoint: every `checkpoint_every` updates (at a chunk's
  end), at the end, when `stop` (the list `stop_signals` yields) holds a signal (then Stopped, exit 128 + the
  signal) and, when a chunk's curves or `state.params` are not finite, for the state before that chunk (then
  Stopped, NONFINITE_EXIT). `log(update, metrics, updates_per_s)` gets each chunk's means. `sharding` (a pytree
  like `state`) pins the state's placement (`args` are replicated). `programs` ({n: compiled chunk}) shares
  compiled chunks between calls with states of one shape. Returns (state, {"compile_s", "train_s"}).
  """
  compiled, timing = {} if programs is None else programs, {"compile_s": 0.0, "train_s": 0.0}
  done = saved = int(state.update)
  while done < total:
    n = min(chunk, total - done)  # a shorter last chunk compiles once more
    if n not in compiled:
      t0 = time.perf_counter()
      # the curves come back replicated: left to XLA, a reduction over a sharded batch may land on one device,
      # which another process cannot read
      pinned = (
        {}
        if sharding is None
        else {
          "in_shardings": (sharding, *devices.replicated(sharding, args)),
          "out_shardings": (sharding, devices.replicated(sharding, 0)),  # one replicated sharding: every curve
        }
      )
      compiled[n] = jax.jit(lambda s, *a, n=n: run(s, n, *a), **pinned).lower(state, *args).compile()
      timing["compile_s"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    new, part = compiled[n](state, *args)
    part = devices.to_host(part)  # (on several hosts: every host's agents)
    finite = bool(_all_finite(new.params))
    seconds = time.perf_counter() - t0
    nonfinite = {name: np.flatnonzero(~np.isfinite(values).all(0)) for name, values in part.items()}
    first = min(((u[0], name) for name, u in nonfinite.items() if u.size), default=None)  # (update in chunk, curve)
    if first is not None or not finite:
      save(state, curves, timing)
      where = f"{first[1]} at update {done + first[0] + 1}" if first else f"parameters after update {done + n}"
      raise Stopped(f"non-finite {where} of {total}; the last good checkpoint is at update {done}", NONFINITE_EXIT)
    for name, values in part.items():
      curves[name][:, done : done + n] = values
    state, done = new, done + n
    timing["train_s"] += seconds
    log(done, {name: np.nanmean(values) for name, values in part.items()}, n / seconds)
    stopping = devices.any_process(bool(stop))  # on several hosts: a signal to any of them stops all, together
    if stopping or done - saved >= checkpoint_every or done == total:
      save(state, curves, timing)
      saved = done
    if stopping and done < total:
      signum = stop[0] if stop else signal.SIGTERM  # a process that caught none stops as if terminated
      raise Stopped(f"{signal.Signals(signum).name} at update {done} of {total}; checkpoint saved", 128 + signum)
  return state, timing
