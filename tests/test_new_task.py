"""The README's new-task example as written: its files copied into a package beside jaxnav's own tasks, its
registry line added, then trained and resumed by `jaxnav.train` like any registered task."""

import importlib
import json
import re
import sys
from pathlib import Path

import pytest

import jaxnav.tasks
from jaxnav.tasks import TASKS
from jaxnav.train import main as train_main

README = Path(__file__).parents[1] / "README.md"


def example_files() -> dict:
  """{path: source} of the README's python blocks that start with a `# jaxnav/...` path comment."""
  text = README.read_text()
  section = text[text.index("**A new task**") : text.index("## Layout of the repository")]
  blocks = re.findall(r"```python\n# (jaxnav/[^\s,]+)[^\n]*\n(.*?)```", section, re.S)
  return {path: source for path, source in blocks}


@pytest.fixture
def pointnav(tmp_path, monkeypatch):
  """The example's package importable as jaxnav.tasks.pointnav and registered as its README line says."""
  files = example_files()
  assert set(files) == {"jaxnav/tasks/pointnav/config.py", "jaxnav/tasks/pointnav/run.py", "jaxnav/tasks/__init__.py"}
  package = tmp_path / "pointnav"
  package.mkdir()
  (package / "__init__.py").write_text("")
  for path in ("config.py", "run.py"):
    (package / path).write_text(files[f"jaxnav/tasks/pointnav/{path}"])
  monkeypatch.setattr(jaxnav.tasks, "__path__", [*jaxnav.tasks.__path__, str(tmp_path)])
  run = importlib.import_module("jaxnav.tasks.pointnav.run")
  key, value = files["jaxnav/tasks/__init__.py"].strip().rstrip(",").split(": ")
  monkeypatch.setitem(TASKS, eval(key), eval(value, vars(run)))  # the registry line, as written
  yield
  for name in [m for m in sys.modules if m.startswith("jaxnav.tasks.pointnav")]:
    del sys.modules[name]


def test_the_readme_example_registers_trains_and_resumes_a_new_task(pointnav, tiny_spec_file, tmp_path, capsys):
  base = ["--task", "pointnav", "--spec", str(tiny_spec_file), "--updates", "10", "--log-every", "5"]
  with pytest.raises(SystemExit) as e:
    train_main(["--task", "pointnav", "--help"])
  assert e.value.code == 0 and "--lr" in capsys.readouterr().out
  assert train_main(base + ["--lr", "0", "--out", str(tmp_path / "never")]) == 2
  assert "--lr must be positive" in capsys.readouterr().err and not (tmp_path / "never").exists()

  out = tmp_path / "run"
  assert train_main(base + ["--out", str(out)]) == 0
  summary = json.loads((out / "summary.json").read_text())
  assert len(summary["success"]) == 2 and (out / "checkpoints" / "ppo.npz").is_file()
  assert (out / "resume" / "ppo.npz").is_file() and (out / "metrics.jsonl").read_text().strip()
  assert train_main(["--resume", str(out)]) == 0  # finished: resumed at its last update, the same summary
  assert json.loads((out / "summary.json").read_text())["success"] == summary["success"]
  log = (out / "metrics.jsonl").read_text()
  capsys.readouterr()
  assert train_main(base + ["--out", str(out), "--overwrite"]) == 0  # a fresh run there: it continues nothing
  assert "resuming" not in capsys.readouterr().out
  assert (out / "metrics.jsonl").read_text().count("\n") == log.count("\n")
  assert json.loads((out / "summary.json").read_text())["success"] == summary["success"]
