"""Live progress of chunked training: a progress bar on stderr, DIR/metrics.jsonl, and TensorBoard events."""

import json
import sys
import time
from pathlib import Path


class RunLog:
  """One run directory's log; `log` is called on the host between jitted chunks, never inside one."""

  def __init__(self, out: Path, tensorboard: bool = False, stream=sys.stderr):
    self.metrics = open(out / "metrics.jsonl", "a")  # a resumed run appends after its checkpoint's updates
    self.stream = stream
    self.writer = None
    if tensorboard:
      from tensorboardX import SummaryWriter

      self.writer = SummaryWriter(str(out / "tensorboard"))

  def log(self, name: str, update: int, total: int, metrics: dict, updates_per_s: float) -> None:
    """Records the mean metrics of the chunk that ended at `update` (of `total`) for run `name`."""
    values = {k: float(v) for k, v in metrics.items()}
    record = {
      "run": name,
      "update": update,
      **values,
      "updates_per_s": round(updates_per_s, 2),
      "time": round(time.time(), 3),
    }
    self.metrics.write(json.dumps(record) + "\n")
    self.metrics.flush()
    if self.writer is not None:
      for key, value in values.items():
        self.writer.add_scalar(f"{name}/{key}", value, update)
      self.writer.add_scalar(f"{name}/updates_per_s", updates_per_s, update)
      self.writer.flush()
    success = values.get("success", values.get("outer_success"))  # MAML: success with the adapted parameters
    self.stream.write(bar(name, update, total, updates_per_s, success, tty=self.stream.isatty()))
    self.stream.flush()

  def close(self) -> None:
    self.metrics.close()
    if self.writer is not None:
      self.writer.close()


def bar(name: str, done: int, total: int, rate: float, success=None, tty: bool = False, width: int = 24) -> str:
  """'[gcn] ██████░░░░ 250/500 updates, 41.3 updates/s, success 0.812' — redrawn in place on a terminal."""
  filled = round(width * done / max(total, 1))
  text = f"[{name}] {'█' * filled}{'░' * (width - filled)} {done}/{total} updates, {rate:,.1f} updates/s"
  if success is not None:
    text += f", success {success:.3f}"
  return ("\r" + text + ("\n" if done >= total else "")) if tty else text + "\n"
