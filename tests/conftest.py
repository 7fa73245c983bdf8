"""Shared fixtures: the default spec, env, 1,024 layouts compiled once; every task's tiny CLI run, made once per
worker; a SIGINT-on-cue runner for the train CLI."""

import os
import signal
import socket
import subprocess
import sys
import tempfile

# The CLIs' persistent compilation cache goes to a fresh folder for the session, not the user's ~/.cache.
os.environ.setdefault("JAXNAV_COMPILE_CACHE", tempfile.mkdtemp(prefix="jaxnav-test-xla-"))
# Two host CPU devices, so the sharded runs can be checked against single-device ones in the same process
# (everything else runs on device 0 as usual). The tests' programs are small and most of their time is XLA
# compiling them: LLVM's optimisation level 0 compiles in ~0.6x the time (the subprocesses and notebook kernels
# inherit it), and XLA's older CPU emitters instead of its fusion emitters in ~0.7x of that again (the tiny objnav
# A2C chunk: 26 s -> 18 s here).
os.environ["XLA_FLAGS"] = (
  os.environ.get("XLA_FLAGS", "")
  + " --xla_force_host_platform_device_count=2 --xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false"
)

import jax  # noqa: E402
import numpy as np
import pytest
from tiny import CASES, tiny_toml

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


@pytest.fixture(scope="session")
def tiny_spec_file(tmp_path_factory):
  path = tmp_path_factory.mktemp("spec") / "tiny.toml"
  path.write_text(tiny_toml())
  return path


@pytest.fixture(scope="session")
def trained(tmp_path_factory, tiny_spec_file):
  """trained(task, meta) -> (argv naming the task and spec, out folder) of `jaxnav.train` on the tiny flags of
  CASES[(task, meta)]. Made once per worker: tests/test_cli.py re-scores it, the task's own tests read it (the
  same xdist group, see below)."""
  from jaxnav.train import main as train_main

  runs = {}

  def get(task: str, meta: str):
    if (task, meta) not in runs:
      spec, flags, _ = CASES[task, meta]
      base = ["--task", task, "--meta", meta] + (["--spec", str(tiny_spec_file)] if spec == "tiny" else [])
      out = tmp_path_factory.mktemp(f"{task}-{meta}") / "run"
      code = train_main(base + flags + ["--out", str(out)])
      runs[task, meta] = (base, out) if code == 0 else code  # a failed run fails its readers at once, not again
    if not isinstance(runs[task, meta], tuple):
      pytest.fail(f"jaxnav.train {task} {meta} exited {runs[task, meta]}")
    return runs[task, meta]

  return get


@pytest.fixture
def two_processes():
  """run(argv) -> ([exit status], [output]) of `python -m jaxnav.train argv` as 2 local processes over
  jax.distributed (one CPU device each, a free localhost port for the coordinator)."""

  def run(argv):
    with socket.socket() as s:
      s.bind(("localhost", 0))
      port = s.getsockname()[1]
    cmd = [sys.executable, "-m", "jaxnav.train", *argv, "--coordinator", f"localhost:{port}", "--num-processes", "2"]
    flags = os.environ["XLA_FLAGS"].replace("device_count=2", "device_count=1")  # one device each, same flags
    env = {**os.environ, "XLA_FLAGS": flags}
    procs = [
      subprocess.Popen(
        cmd + ["--process-id", str(i)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
      )
      for i in (0, 1)
    ]
    logs = [p.communicate(timeout=600)[0] for p in procs]
    return [p.returncode for p in procs], logs

  return run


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


# The end-to-end CLI cases whose run another test file reads too: they join that file's xdist group.
# Files whose tests share no module fixture: a group per test, so that both workers take them.
PER_TEST = {"test_cli", "test_notebooks"}
SHARED_RUNS = {
  "keys-none": "test_workflow",
  "keys-maml": "test_keys_maml",
  "objnav-none": "test_objnav",
  "objnav-maml": "test_objnav_maml",
  "objnav-savn": "test_savn",
  "roomnav-none": "test_roomnav",
}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
  """The xdist groups (`--dist loadgroup`): each test file is one group, so its module fixtures compile once; the
  end-to-end CLI cases and the notebooks are a group each, so that both workers share those minutes, except the
  CLI cases whose run another file reads (SHARED_RUNS). The CLI cases go last, so that a shared run is made by the
  file that reads it most."""
  for item in items:
    name = item.module.__name__
    case = item.callspec.id if name == "test_cli" and hasattr(item, "callspec") else None
    group = SHARED_RUNS.get(case, item.nodeid) if case else item.nodeid if name in PER_TEST else name
    item.add_marker(pytest.mark.xdist_group(group))
  items.sort(key=lambda item: item.module.__name__ == "test_cli")
