"""The keys study on a small budget: agents learn far beyond random (the CLI and pre-training: test_workflow.py)."""

import jax
import numpy as np
import pytest

from jaxnav.tasks.keys import evaluate as kev
from jaxnav.tasks.keys import trainer as ktrain
from jaxnav.tasks.keys.config import KeysConfig, Splits

CFG = KeysConfig(models=2, inits=2, train_episodes=1000, splits=Splits(houses=16), eval_episodes=100)


@pytest.fixture(scope="module")
def trained(spec):
  params, houses, curves = jax.jit(ktrain.make_train(CFG, spec))(jax.random.key(0))
  results = kev.make_evaluate(CFG, spec)(jax.random.key(1), {"gcn": params}, houses)
  return params, curves, kev.summarise(results)


def test_shapes_and_summary_fields(trained):
  params, curves, summary = trained
  assert params["theta_t"].shape[0] == CFG.agents
  assert curves["success"].shape == (CFG.agents, CFG.updates)
  for split in kev.SPLITS:
    for policy in ("random", "oracle", "gcn"):
      entry = summary[split][policy]
      assert set(entry) == {"success_mean", "success_std", "success_ci95", "steps_mean", "steps_std"}
      assert 0.0 <= entry["success_mean"] <= 1.0


def test_gcn_learns_far_beyond_random(trained):
  _, curves, summary = trained
  first, last = np.asarray(curves["success"])[:, :20].mean(), np.asarray(curves["success"])[:, -50:].mean()
  assert last > first + 0.3
  for split in ("train_envs", "unseen_envs"):
    assert summary[split]["gcn"]["success_mean"] > summary[split]["random"]["success_mean"] + 0.35
  assert summary["unseen_envs"]["oracle"]["success_mean"] >= 0.95
