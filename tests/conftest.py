"""Shared fixtures: the default spec, env, 1,024 layouts compiled once; a SIGINT-on-cue runner for the train CLI."""

import os
import signal
import subprocess
import sys
import tempfile

# The CLIs' persistent compilation cache goes to a fresh folder for the session, not the user's ~/.cache.
os.environ.setdefault("JAXNAV_COMPILE_CACHE", tempfile.mkdtemp(prefix="jaxnav-test-xla-"))
# Two host CPU devices, so the sharded runs can be checked against single-device ones in the same process
# (everything else runs on device 0 as usual). The tests' programs are small and most of their time is XLA
# compiling them: LLVM's optimisation level 0 compiles in ~0.6x the time (the subprocesses and notebook kernels
# inherit it).
os.environ["XLA_FLAGS"] = (
  os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2 --xla_backend_optimization_level=0"
)

import jax  # noqa: E402
import numpy as np
import pytest

from jaxnav.envs.objnav import ObjectNav
from jaxnav.layout import make_generator
from jaxnav.spec import default_spec


@pytest.fixture(scope="session")
def spec():
  return default_spec()


@pytest.fixture(scope="session")
def env(spec):
  return ObjectNav(spec)


@pytest.fixture(scope="session")
def sample_batch(spec):
  """jit(vmap(sample_layout)) under the keys-paper rules, compiled once for the whole session."""
  return jax.jit(jax.vmap(make_generator(spec, spec.ruleset("keys"))))


@pytest.fixture(scope="session")
def layouts(sample_batch):
  """1,024 layouts as numpy arrays."""
  batch = sample_batch(jax.random.split(jax.random.key(2026), 1024))
  return jax.tree_util.tree_map(np.asarray, batch)


@pytest.fixture
def interrupted():
  """run(argv, prefix) -> (exit status, stderr) of `python -m jaxnav.train argv`, sent SIGINT as soon as it prints
  a line starting with `prefix` (its signal handlers are in place by then)."""

  def run(argv, prefix):
    child = subprocess.Popen(
      [sys.executable, "-m", "jaxnav.train", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    for line in child.stdout:
      if line.startswith(prefix):
        child.send_signal(signal.SIGINT)
        break
    _, err = child.communicate(timeout=600)
    return child.returncode, err

  return run


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
  """The xdist groups (`--dist loadgroup`): each test file is one group, so its module fixtures compile once, except
  the end-to-end CLI cases, a group each, so that both workers share those minutes."""
  for item in items:
    name = item.module.__name__
    item.add_marker(pytest.mark.xdist_group(item.nodeid if name == "test_cli" else name))
