"""The keys study end to end on a small budget: agents learn far beyond random; the CLI writes its outputs."""
import json
import subprocess
import sys

import jax
import numpy as np
import pytest

from jaxnav import keys_study as ks

CFG = ks.KeysConfig(models=2, inits=2, episodes=1000, houses=16, eval_episodes=100)


@pytest.fixture(scope="module")
def trained(spec):
  params, houses, curves = jax.jit(ks.make_train(CFG, spec))(jax.random.key(0))
  results = ks.make_evaluate(CFG, spec)(jax.random.key(1), {"gcn": params}, houses)
  return params, curves, ks.summarise(results)


def test_shapes_and_summary_fields(trained):
  params, curves, summary = trained
  assert params["theta"].shape[0] == CFG.agents
  assert curves["success"].shape == (CFG.agents, CFG.updates)
  for split in ks.SPLITS:
    for policy in ("random", "oracle", "gcn"):
      entry = summary[split][policy]
      assert set(entry) == {"success_mean", "success_std", "steps_mean", "steps_std"}
      assert 0.0 <= entry["success_mean"] <= 1.0


def test_proxy_pretraining_starts_learning_ahead(spec):
  """Seed 000's claim, at a small scale: pre-trained agents succeed more early in REINFORCE training."""
  cfg = ks.KeysConfig(models=2, inits=2, episodes=400, houses=16, pretrain_steps=100)
  _, _, with_pre = jax.jit(ks.make_train(cfg, spec))(jax.random.key(3))
  plain = ks.KeysConfig(models=2, inits=2, episodes=400, houses=16)
  _, _, without = jax.jit(ks.make_train(plain, spec))(jax.random.key(3))
  assert np.asarray(with_pre["success"])[:, :10].mean() > np.asarray(without["success"])[:, :10].mean() + 0.1


def test_gcn_learns_far_beyond_random(trained):
  _, curves, summary = trained
  first, last = np.asarray(curves["success"])[:, :20].mean(), np.asarray(curves["success"])[:, -50:].mean()
  assert last > first + 0.3
  for split in ("train_envs", "unseen_envs"):
    assert summary[split]["gcn"]["success_mean"] > summary[split]["random"]["success_mean"] + 0.35
  assert summary["unseen_envs"]["oracle"]["success_mean"] >= 0.95


def test_train_then_eval_cli(tmp_path):
  """train writes its outputs and checkpoints; eval of the checkpoints reproduces the summary; foreign files exit 2."""
  out, again = tmp_path / "keys", tmp_path / "eval"
  res = subprocess.run([sys.executable, "-m", "jaxnav.train", "--models", "1", "--inits", "1", "--train-episodes",
                        "16", "--eval-episodes", "8", "--houses", "2", "--pretrain-steps", "3",
                        "--embodied-episodes", "2", "--out", str(out), "--compile-cache", str(tmp_path / "xla")],
                       capture_output=True, text=True)
  assert res.returncode == 0, res.stderr
  assert any((tmp_path / "xla").iterdir())  # the persistent compilation cache is on by default
  summary = json.loads((out / "summary.json").read_text())
  assert summary["unseen_targets"]["random"]["success_mean"] >= 0 and summary["run"]["agents"] == 1
  assert "gcn_pretrained" in summary["unseen_envs"] and 0 < summary["random_analytic"]["unseen_envs"] < 1
  assert set(summary["embodied"]) == {"random", "oracle", "gcn", "gcn_pretrained"}
  assert summary["embodied"]["oracle"]["success_mean"] == 1.0
  assert "| unseen_envs | gcn |" in (out / "table.md").read_text()
  for png in ("curves.png", "pretraining.png", "classwise.png"):
    assert (out / png).stat().st_size > 10_000
  assert str(out) in res.stdout and json.loads((out / "config.json").read_text())["train_episodes"] == 16

  res = subprocess.run([sys.executable, "-m", "jaxnav.eval", "--task", "keys", "--checkpoint", str(out),
                        "--out", str(again)], capture_output=True, text=True)
  assert res.returncode == 0, res.stderr
  evaluated = json.loads((again / "summary.json").read_text())
  assert {k: v for k, v in evaluated.items() if k != "run"} == {k: v for k, v in summary.items() if k != "run"}

  from jaxnav import checkpoint
  checkpoint.save(tmp_path / "objnav.npz", {"w": np.zeros(3)}, {"task": "objnav"})
  (tmp_path / "empty").mkdir()
  for bad, message in ((tmp_path / "objnav.npz", "not keys"), (tmp_path / "empty", "no checkpoints"),
                       (tmp_path / "missing", "no such checkpoint")):
    res = subprocess.run([sys.executable, "-m", "jaxnav.eval", "--checkpoint", str(bad), "--out",
                          str(tmp_path / "never")], capture_output=True, text=True)
    assert res.returncode == 2 and message in res.stderr and res.stderr.count("\n") == 1, res.stderr
  assert not (tmp_path / "never").exists()
