"""text-MAML in the MJX houses: bad settings exit 2 with one line (the study end to end: tests/test_cli.py)."""

import pytest

from jaxnav.train import main as train_main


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
