"""text-MAML's study on the keys task: the CLI's outputs on a tiny budget, chunks vs one program, interrupt +
resume (bitwise), task sampling, bad input."""

import json
import signal
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny import KEYS_MAML

from jaxnav import checkpoint
from jaxnav.algos import text_maml
from jaxnav.algos.text_maml import METHODS, Settings
from jaxnav.config import from_dict
from jaxnav.tasks.keys import maml as km
from jaxnav.tasks.keys.config import MamlConfig, Splits
from jaxnav.train import main

TINY = ["--task", "keys", "--meta", "maml", *KEYS_MAML]


@pytest.fixture(scope="module")
def study_run(trained):
  """One tiny study through the CLI (both target encodings share one compiled program; tests/test_cli.py's)."""
  out = trained("keys", "maml")[1]
  return out, json.loads((out / "summary.json").read_text())


def test_summary_has_every_scenario_and_method(study_run):
  out, summary = study_run
  for scenario in km.SCENARIOS:
    for method in METHODS:
      r = summary[method][scenario]
      assert 0 <= r["success"] <= 1 and 1 <= r["steps"] <= 10 and len(r["success_curve"]) == 3
      assert r["seeds"] == 2
  assert set(summary["ablation_target_encoding"]) == {"word", "onehot"}
  assert summary["run"]["word_targets"]["compile_s"] > 0 and summary["run"]["onehot_targets"]["wall_s"] > 0
  table = (out / "table.md").read_text()
  assert "MAML" in table and "onehot targets" in table
  for name in ("adaptation.png", "meta_training.png", "curves.npz", "checkpoints/maml.npz", "config.json"):
    assert (out / name).exists(), name


def test_no_adapt_is_the_plain_agent_unchanged(study_run):
  out, _ = study_run
  curves = np.load(out / "curves.npz")
  for scenario in km.SCENARIOS:
    no_adapt, finetune = curves[f"word.{scenario}.no_adapt.success"], curves[f"word.{scenario}.finetune.success"]
    assert no_adapt.shape == (2, 2, 3)  # (seeds, tasks, scored before each of 2 adaptation updates and after)
    # α = 0: the plain agent, scored on the same episodes before every update and after the last, as finetune is
    # before its first
    np.testing.assert_array_equal(no_adapt, np.broadcast_to(no_adapt[..., :1], no_adapt.shape))
    np.testing.assert_array_equal(no_adapt[..., 0], finetune[..., 0])
  assert curves["word.outer_success"].shape == (2, 4)


def test_study_in_chunks_is_the_one_program_study(study_run, spec):
  """km.run (begin, all N meta-updates in one scan, finish) gives what the CLI's chunks of 2 gave."""
  out, _ = study_run
  cfg = from_dict(MamlConfig, json.loads((out / "config.json").read_text())["resolved"])  # the run's own
  assert cfg.target_encoding == "word" and cfg.maml.iterations == 4
  seed_keys = jax.random.split(jax.random.key(0), 2)
  results = jax.jit(jax.vmap(partial(km.run, cfg, spec)))(seed_keys)
  curves = np.load(out / "curves.npz")
  np.testing.assert_array_equal(results["curves"]["outer_success"], curves["word.outer_success"])
  np.testing.assert_array_equal(results["curves"]["plain_success"], curves["word.plain_success"])
  np.testing.assert_array_equal(results["unseen_model"]["maml"]["success"], curves["word.unseen_model.maml.success"])


def test_interrupted_then_resumed_study_is_bitwise_identical(study_run, tmp_path, interrupted):
  """SIGINT while the first encoding compiles: it stops after one chunk of 2 meta-updates with a checkpoint;
  --resume finishes both encodings exactly as the uninterrupted run did."""
  out, summary = study_run
  part = tmp_path / "part"
  code, err = interrupted([*TINY, "--out", str(part)], "[maml_word]")
  assert code == 128 + signal.SIGINT, err
  assert checkpoint.read_meta(part / "resume" / "maml_word.npz")["update"] == 2
  assert main(["--resume", str(part)]) == 0
  with np.load(out / "curves.npz") as a, np.load(part / "curves.npz") as b:
    assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)
  with np.load(out / "checkpoints" / "maml.npz") as a, np.load(part / "checkpoints" / "maml.npz") as b:
    assert all(np.array_equal(a[k], b[k]) for k in a.files if k != "header")
  resumed = json.loads((part / "summary.json").read_text())
  assert {k: v for k, v in resumed.items() if k != "run"} == {k: v for k, v in summary.items() if k != "run"}


def test_tasks_come_from_their_scenario(spec):
  cfg = MamlConfig(splits=Splits(houses=4, model_support=""), maml=Settings(train_models=2, unseen_models=2))
  _, can_host = jax.jit(partial(km.sample_houses, cfg, spec))(jax.random.key(0))
  weights = text_maml.task_weights(
    can_host, ~text_maml.seen_models(cfg.maml), km.unseen_targets(spec, cfg)
  )  # both_unseen
  tasks = np.asarray(text_maml.sample_tasks(jax.random.key(1), weights, 64))
  assert (tasks[:, 0] >= cfg.maml.train_models).all()
  assert np.isin(np.asarray(spec.target_names)[tasks[:, 1]], cfg.splits.held_out_targets).all()
  assert np.asarray(can_host)[tasks[:, 0]].any(1)[np.arange(64), tasks[:, 1]].all()  # a house can host it


def test_onehot_targets_carry_no_word_similarity(spec):
  vectors = km.target_vectors(spec, MamlConfig(target_encoding="onehot"))
  assert vectors.shape[0] == spec.num_targets
  np.testing.assert_array_equal(vectors @ vectors.T, jnp.eye(spec.num_targets))


def test_bad_maml_flags_exit_2_with_one_line(capsys, tmp_path):
  for args in (
    ("--task", "keys", "--meta", "reptile"),
    ("--task", "objnav", "--meta", "reptile"),
    ("--task", "keys", "--meta", "maml", "--iterations", "0"),
    ("--task", "keys", "--meta", "maml", "--held-out-targets", "unicorn"),
    ("--task", "keys", "--meta", "maml", "--inner-lr", "-1"),
    ("--task", "keys", "--meta", "maml", "--target-encoding", "bits"),
  ):
    try:  # in-process: argparse exits, a bad config returns 2
      code = main(list(args) + ["--out", str(tmp_path / "never")])
    except SystemExit as e:
      code = e.code
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, (args, err)
  assert not (tmp_path / "never").exists()  # nothing written
