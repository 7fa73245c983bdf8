"""text-MAML in the MJX houses: tests/test_cli.py's tiny run adapts every method from its own start; bad settings
exit 2 with one line."""

import numpy as np
import pytest

from jaxnav.tasks.objnav.maml import SCENARIOS
from jaxnav.train import main as train_main


def test_run_adapts_every_method_from_its_own_start(trained):
  """no_adapt (α = 0) and finetune start from the same plain agent and score it on the same greedy episodes, so
  their first points agree in every scenario and no_adapt's curve stays there; every curve has U + 1 points
  (before each update, after the last)."""
  _, out = trained("objnav", "maml")
  with np.load(out / "curves.npz") as curves:
    for scenario in SCENARIOS:
      for field in ("success", "spl"):
        no_adapt, finetune = curves[f"{scenario}.no_adapt.{field}"], curves[f"{scenario}.finetune.{field}"]
        np.testing.assert_array_equal(no_adapt[..., 0], finetune[..., 0])
        np.testing.assert_array_equal(no_adapt, np.broadcast_to(no_adapt[..., :1], no_adapt.shape))
      assert curves[f"{scenario}.maml.success"].shape == (1, 2, 3)  # (seeds, tasks, adapt-updates 2 + 1)
  assert (out / "adaptation.png").stat().st_size > 10_000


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
