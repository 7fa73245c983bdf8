"""objnav PPO over jax.distributed: two local processes of one CPU device each train as one process of two."""

import jax
import numpy as np
from tiny import CASES

from jaxnav.train import main as train_main


def curves(path):
  with np.load(path) as data:
    return {k: data[k] for k in data.files}


def test_two_processes_train_like_two_devices(tiny_spec_file, tmp_path, two_processes):
  """The tiny objnav PPO run with its env batch over 2 devices: in 2 processes (Gloo collectives) the same
  curves as in one process, to float tolerance; process 0 writes the run."""
  assert jax.device_count() == 2  # conftest's XLA_FLAGS
  flags = ["--task", "objnav", "--spec", str(tiny_spec_file), *CASES["objnav", "none"][1]]
  flags += ["--eval-episodes", "0", "--c-twin-episodes", "0", "--devices", "2"]
  one, two = tmp_path / "one", tmp_path / "two"
  assert train_main(flags + ["--out", str(one)]) == 0
  codes, logs = two_processes(flags + ["--out", str(two)])
  assert codes == [0, 0], logs
  a, b = curves(one / "curves.npz"), curves(two / "curves.npz")
  assert a.keys() == b.keys() and a["ppo.episodes"].sum() > 0
  for k in a:
    np.testing.assert_allclose(b[k], a[k], rtol=1e-4, atol=1e-5, err_msg=k)
  assert (two / "summary.json").exists() and (two / "checkpoints").is_dir()
