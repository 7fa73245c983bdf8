"""The keys study's report — trained agents beside the random and oracle policies on the same episodes, the table
beside the paper's, the class-wise plot, the embodied check — and loading a run's checkpoints for jaxnav.eval."""

from pathlib import Path

import jax

from jaxnav import checkpoint
from jaxnav.spec import SceneSpec
from jaxnav.tasks.keys import embodied
from jaxnav.tasks.keys import evaluate as kev
from jaxnav.tasks.keys import trainer as ktrain
from jaxnav.tasks.keys.config import KeysConfig
from jaxnav.tasks.keys.plots import keys_classwise, keys_table
from jaxnav.workflow import read_run, rescore


def report(cfg: KeysConfig, spec: SceneSpec, trained: dict, key, out: Path) -> dict:
  """Scores {name: (params, houses)} and the random and oracle baselines on the same episodes; writes the
  table and class-wise plot to `out`; returns summary.json's body."""
  houses = next(iter(trained.values()))[1]  # every variant trained on the same houses (same key)
  results = kev.make_evaluate(cfg, spec)(key, {name: p for name, (p, _) in trained.items()}, houses)
  summary = kev.summarise(results)
  summary["random_analytic"] = kev.random_expectation(key, cfg, spec)
  summary["classwise"] = kev.classwise(results, spec, cfg)
  if cfg.embodied_episodes:
    summary["embodied"] = embodied.evaluate(
      cfg, spec, {n: p for n, (p, _) in trained.items()}, jax.random.fold_in(key, len(kev.SPLITS))
    )
  (out / "table.md").write_text(keys_table(summary, kev.PAPER))
  keys_classwise(summary["classwise"], out / "classwise.png")
  print((out / "table.md").read_text())
  return summary


def load(path: Path, spec: SceneSpec):
  """(KeysConfig, {name: (params, houses)}, seed) from a run directory or one checkpoint file."""
  cfg, files = read_run(path, KeysConfig, "keys")  # gcn, then gcn_pretrained
  trained, seed = {}, None
  like = jax.eval_shape(ktrain.make_train(cfg, spec), jax.random.key(0))
  for f, meta in files:
    seed = meta.get("seed")
    tree, _ = checkpoint.load(f, {"params": like[0], "houses": like[1]})
    trained[meta.get("policy", f.stem)] = tree["params"], tree["houses"]
  return cfg, trained, seed


def evaluate(loaded, spec: SceneSpec, episodes, seed, out: Path):
  """jaxnav.eval's step: re-scores loaded checkpoints with `episodes` per agent and split (default: the run's,
  or the default budget for a train-only run) -> (summary, output files)."""
  score = lambda cfg, trained, key: (report(cfg, spec, trained, key, out), ["table.md", "classwise.png"])
  return rescore(loaded, episodes, seed, out, score, "agents")
