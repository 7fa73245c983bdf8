"""Configs as flags: dataclass fields become per-task flags, TOML recipes set them and flags override; bad recipes
are one line and exit 2; a config survives its JSON round trip."""

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from jaxnav import checkpoint
from jaxnav.algos.text_maml import Settings
from jaxnav.config import flat_fields, from_dict
from jaxnav.tasks import TASKS
from jaxnav.tasks.keys.config import KeysConfig, MamlConfig
from jaxnav.tasks.objnav.config import MetaConfig, SavnConfig, Start
from jaxnav.train import parse, parser
from jaxnav.workflow import RunConfig, check_resume, resume_meta

RECIPES = Path(__file__).parents[1] / "train"


def write(tmp_path, text):
  path = tmp_path / "recipe.toml"
  path.write_text(text)
  return str(path)


def test_recipe_sets_defaults_and_flags_override(tmp_path):
  recipe = write(tmp_path, 'task = "keys"\n[study]\nmodels = 7\nlr = 0.5\nheld-out-targets = ["fork", "milk"]\n')
  cfg = parse(["--config", recipe, "--lr", "0.01"])[3]
  assert cfg.models == 7 and cfg.lr == 0.01 and cfg.splits.held_out_targets == ("fork", "milk")
  assert parse(["--task", "keys"])[3].models == 4  # a recipe changes nothing beyond its own parse


@pytest.mark.parametrize(
  "text, message",
  [
    ("modles = 3\n", "unknown setting 'modles'"),
    ("models = 2.5\n", "should be int"),
    ("lr = 'fast'\n", "should be float"),
    ("overwrite = 1\n", "should be true/false"),
    ("models = \n", "not valid TOML"),
    ("envs = 8\n", "unknown setting 'envs'"),  # an objnav setting in a keys recipe
  ],
)
def test_bad_recipes_exit_2_with_one_line(tmp_path, capsys, text, message):
  with pytest.raises(SystemExit) as e:
    parse(["--config", write(tmp_path, 'task = "keys"\n' + text)])
  err = capsys.readouterr().err
  assert e.value.code == 2 and message in err and err.count("\n") == 1


def test_missing_recipe_exits_2(tmp_path, capsys):
  with pytest.raises(SystemExit) as e:
    parse(["--config", str(tmp_path / "nope.toml")])
  assert e.value.code == 2 and "no such file" in capsys.readouterr().err


def test_shipped_recipes_parse():
  name, task, _, cfg, run = parse(["--config", str(RECIPES / "keys.toml")])
  assert (name, type(cfg), cfg.models, cfg.inits, cfg.train_episodes, run.seed) == ("keys", KeysConfig, 20, 10, 1000, 0)
  _, task, args, cfg, _ = parse(["--config", str(RECIPES / "keys_maml.toml")])
  assert (args.meta, type(cfg), cfg.maml.seeds, cfg.onehot_ablation, cfg.splits.model_support) == (
    "maml",
    MamlConfig,
    3,
    True,
    "",
  )


@pytest.mark.parametrize("name, meta", list(TASKS))
def test_help_lists_every_flag_of_the_task_with_its_default_and_help(name, meta, capsys):
  task = TASKS[name, meta]
  p = parser(name, meta, task)
  with pytest.raises(SystemExit) as e:
    p.parse_args(["--help"])
  text = " ".join(capsys.readouterr().out.split())  # unwrap the lines
  flags = [a for a in p._actions if a.dest not in ("help",) and a.help != argparse.SUPPRESS]
  fields = {f.name for f, _ in flat_fields(task.config)}  # nested configs (splits, learning, ...) flattened
  assert e.value.code == 0 and fields <= {a.dest for a in flags}
  for action in flags:
    assert action.help and action.option_strings[0] in text, action.dest
  assert text.count("(default: ") == len(flags)
  # each task shows its own flags only
  assert ("--inits" in text) == ((name, meta) == ("keys", "none"))
  assert ("--envs" in text) == (name in ("objnav", "roomnav") and meta != "maml")  # text-MAML's: tasks × episodes
  assert ("--iterations" in text) == (meta == "maml")


def test_configs_survive_their_json_round_trip():
  for cfg in (KeysConfig(models=3), MamlConfig(maml=Settings(seeds=2))):
    assert from_dict(type(cfg), json.loads(json.dumps(dataclasses.asdict(cfg)))) == cfg
  with pytest.raises(TypeError):
    from_dict(KeysConfig, {"modles": 3})


def test_a_config_written_before_text_mamls_settings_were_grouped_still_reads():
  """Before 2026-12-18 a keys text-MAML run's config.json had `iterations`, `meta_batch`, ... at the top level."""
  grouped = dataclasses.asdict(MamlConfig(maml=Settings(iterations=7, meta_batch=3)))
  resolved = {**{k: v for k, v in grouped.items() if k != "maml"}, **grouped["maml"]}  # the old, flat layout
  resolved = json.loads(json.dumps(resolved))
  cfg = from_dict(MamlConfig, resolved)
  assert (cfg.maml.iterations, cfg.maml.meta_batch, cfg.maml.trajectories) == (7, 3, Settings().trajectories)
  assert from_dict(MamlConfig, json.loads(json.dumps(dataclasses.asdict(cfg)))) == cfg


def test_the_committed_meta_runs_configs_written_before_the_start_part_still_read():
  """SAVN's and text-MAML's runs recorded their PPO start's settings (start_steps, ..., pilot_gate) at the top level
  before they became the Start part: they read into it, and the flat layout's round trip is the grouped one."""
  root = Path(__file__).parents[1] / "eval" / "objnav_meta"
  for cls, run, steps in ((SavnConfig, "savn", 2_000_000), (MetaConfig, "maml", 4_000_000)):
    resolved = json.loads((root / run / "config.json").read_text())["resolved"]
    assert "start_steps" in resolved and "start" not in resolved  # the old layout
    cfg = from_dict(cls, resolved)
    assert cfg.start == Start(start_steps=steps, pilot_gate=0.25)
    assert from_dict(cls, json.loads(json.dumps(dataclasses.asdict(cfg)))) == cfg


def test_resume_takes_a_checkpoint_written_before_the_grouping_and_refuses_another_config(tmp_path):
  cfg, run = MamlConfig(), RunConfig()
  meta = resume_meta("keys", run, "maml_word", cfg)
  flat = {**{k: v for k, v in meta["config"].items() if k != "maml"}, **meta["config"]["maml"]}
  (tmp_path / "resume").mkdir()
  path = tmp_path / "resume" / "maml_word.npz"
  checkpoint.save(path, {"w": np.zeros(1)}, {**meta, "config": flat})
  check_resume("keys", TASKS["keys", "maml"], cfg, run, tmp_path)  # the same run: no CheckpointError
  checkpoint.save(path, {"w": np.zeros(1)}, {**meta, "config": {**flat, "iterations": 1}})
  with pytest.raises(checkpoint.CheckpointError, match="differs in iterations"):
    check_resume("keys", TASKS["keys", "maml"], cfg, run, tmp_path)
