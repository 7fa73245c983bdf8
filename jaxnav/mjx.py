"""`mujoco.mjx`, imported without the notes mujoco-mjx prints when its optional GPU backend (NVIDIA Warp) is not
installed. Only those two exact notes are dropped; anything else printed while importing (a Warp that is installed
but fails, say) still reaches stdout."""

import contextlib
import io
import sys

# what mujoco-mjx 3.17 prints on a machine without the `warp` package (mujoco/mjx/warp/__init__.py)
ABSENT_WARP = ("Failed to import warp: No module named 'warp'", "Failed to import mujoco_warp: No module named 'warp'")

with contextlib.redirect_stdout(io.StringIO()) as _printed:
  from mujoco import mjx  # noqa: E402
sys.stdout.write(
  "".join(line for line in _printed.getvalue().splitlines(keepends=True) if line.rstrip("\n") not in ABSENT_WARP)
)

__all__ = ["mjx"]
