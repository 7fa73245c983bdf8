"""text-MAML in the MJX houses: the study's tasks and scenarios, and `--meta maml` end to end on a tiny house
(summary[method][scenario], the grid, the plots), and bad settings."""

import json

import numpy as np
import pytest
from tiny import tiny_toml

from jaxnav.tasks.objnav import maml as om
from jaxnav.train import main as train_main


def test_maml_cli_adapts_every_method_on_every_scenario(tmp_path):
  spec = tmp_path / "tiny.toml"
  spec.write_text(tiny_toml())
  out = tmp_path / "run"
  assert (
    train_main(
      [
        "--task",
        "objnav",
        "--meta",
        "maml",
        "--spec",
        str(spec),
        "--iterations",
        "2",
        "--meta-batch",
        "2",
        "--trajectories",
        "2",
        "--houses",
        "4",
        "--eval-tasks",
        "2",
        "--task-episodes",
        "2",
        "--adapt-updates",
        "2",
        "--train-horizon",
        "12",
        "--hidden",
        "8",
        "--log-every",
        "1",
        "--grid-inner-lr",
        "0.05",
        "--grid-outer-lr",
        "1e-3",
        "--grid-iterations",
        "1",
        "--out",
        str(out),
      ]
    )
    == 0
  )
  summary = json.loads((out / "summary.json").read_text())
  for method in om.METHODS:
    for scenario in om.SCENARIOS:
      row = summary[method][scenario]
      assert all(0 <= row[f] <= 1 and f"{f}_ci" in row for f in ("success", "spl"))
      assert len(row["success_curve"]) == 3 and row["spl"] <= row["success"] + 1e-9
  # no_adapt does not adapt: its curve is flat (the same evaluation episodes at every point)
  assert all(len(set(summary["no_adapt"][s]["success_curve"])) == 1 for s in om.SCENARIOS)
  assert [c["claim"] for c in summary["claims"]] == ["maml > no_adapt", "maml > finetune", "maml > scratch"]
  assert summary["grid"]["N"] == [1] and len(summary["grid"]["success"][0]) == 1
  for f in ("table.md", "adaptation.png", "meta_training.png", "curves.npz", "checkpoints/maml.npz"):
    assert (out / f).exists(), f
  curves = np.load(out / "curves.npz")
  assert curves["outer_success"].shape == (1, 2)


@pytest.mark.parametrize(
  "argv, message",
  [
    (["--grid-inner-lr", "0.1"], "come together"),
    (["--grid-inner-lr", "x", "--grid-outer-lr", "1", "--grid-iterations", "2"], "take numbers"),
    (["--outer-lr", "-1"], "--outer-lr must be positive"),
    (["--model-support", "nope"], "unknown rule set"),
    (["--iterations", "0"], "--iterations must be at least 1"),
  ],
)
def test_maml_bad_settings_exit_2(argv, message, capsys, tmp_path):
  out = tmp_path / "never"
  with pytest.raises(SystemExit) as e:
    raise SystemExit(train_main(["--task", "objnav", "--meta", "maml", *argv, "--out", str(out)]))
  err = capsys.readouterr().err
  assert e.value.code == 2 and message in err and err.count("\n") == 1, err
  assert not out.exists()
