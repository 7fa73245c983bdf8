"""Worker processes for the multi-process peers: one per core, spawned (jax's threads must not be forked)."""

import multiprocessing
import os


def pin(k: int) -> None:
  """Pins this process to the k-th core it may run on (round robin), where the OS allows it."""
  if hasattr(os, "sched_setaffinity"):
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[k % len(cores)]})


def _serve(conn, setup, args) -> None:
  """A worker: work = setup(*args), then 'ready'; per order, ("done", work(order)), until None. An error is sent
  back as one line instead of leaving the parent waiting."""
  try:
    work = setup(*args)
    conn.send("ready")
    while (order := conn.recv()) is not None:
      conn.send(("done", work(order)))
  except Exception as e:  # noqa: BLE001 - reported to the parent, which raises it
    conn.send(f"error: {type(e).__name__}: {e}")


class Workers:
  """One spawned process per entry of `args`, each running `setup(*args[k])` (a module-level function returning
  `work(order)`); `run(order)` gives every worker the order and returns what each work(order) returned, when the
  last one is done. A context manager: leaving it ends the workers, also on errors."""

  def __init__(self, setup, args: list[tuple]):
    ctx = multiprocessing.get_context("spawn")
    self.conns, self.procs = [], []
    try:
      for a in args:
        parent, child = ctx.Pipe()
        p = ctx.Process(target=_serve, args=(child, setup, a), daemon=True)
        p.start()
        child.close()  # the worker's end: a worker that dies makes recv() fail here instead of hanging
        self.conns.append(parent)
        self.procs.append(p)
      self._replies()
    except BaseException:
      self.close()
      raise

  def _replies(self) -> list:
    out = []
    for c in self.conns:
      reply = c.recv()
      if isinstance(reply, str) and reply.startswith("error"):
        raise RuntimeError(f"bench worker: {reply}")
      out.append(reply[1] if isinstance(reply, tuple) else reply)
    return out

  def run(self, order) -> list:
    for c in self.conns:
      c.send(order)
    return self._replies()

  def close(self) -> None:
    for c in self.conns:
      try:
        c.send(None)
      except OSError:
        pass
    for p in self.procs:
      p.join(10)
      if p.is_alive():
        p.terminate()

  def __enter__(self):
    return self

  def __exit__(self, *exc):
    self.close()
