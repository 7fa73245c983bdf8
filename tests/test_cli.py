"""CLI plumbing: TOML recipes under flags, and the one-line exit-2 errors for bad recipes."""
import argparse
from pathlib import Path

import pytest

from jaxnav.train import parse, parser


def write(tmp_path, text):
  path = tmp_path / "recipe.toml"
  path.write_text(text)
  return str(path)


def test_recipe_sets_defaults_and_flags_override(tmp_path):
  recipe = write(tmp_path, 'task = "keys"\n[study]\nmodels = 7\nlr = 0.5\nheld-out-targets = ["fork", "milk"]\n')
  args = parse(["--config", recipe, "--lr", "0.01"])
  assert args.models == 7 and args.lr == 0.01 and args.held_out_targets == "fork,milk"
  assert parse([]).models == 4  # a recipe changes nothing beyond its own parse


@pytest.mark.parametrize("text, message", [
    ("modles = 3\n", "unknown setting 'modles'"),
    ("models = 2.5\n", "should be int"),
    ("lr = 'fast'\n", "should be float"),
    ("overwrite = 1\n", "should be true/false"),
    ("models = \n", "not valid TOML"),
])
def test_bad_recipes_exit_2_with_one_line(tmp_path, capsys, text, message):
  with pytest.raises(SystemExit) as e:
    parse(["--config", write(tmp_path, text)])
  err = capsys.readouterr().err
  assert e.value.code == 2 and message in err and err.count("\n") == 1


def test_missing_recipe_exits_2(tmp_path, capsys):
  with pytest.raises(SystemExit) as e:
    parse(["--config", str(tmp_path / "nope.toml")])
  assert e.value.code == 2 and "no such file" in capsys.readouterr().err


def test_shipped_recipes_parse():
  args = parse(["--config", str(Path(__file__).parents[1] / "train" / "keys_seed000.toml")])
  assert (args.models, args.inits, args.train_episodes) == (20, 10, 1000)


def test_help_lists_every_flag_with_its_default_and_help(capsys):
  p = parser()
  with pytest.raises(SystemExit) as e:
    p.parse_args(["--help"])
  text = " ".join(capsys.readouterr().out.split())  # unwrap the lines
  flags = [a for a in p._actions if a.dest not in ("help",) and a.help != argparse.SUPPRESS]
  assert e.value.code == 0 and len(flags) > 40
  for action in flags:
    assert action.help and action.option_strings[0] in text, action.dest
  assert text.count("(default: ") == len(flags)
