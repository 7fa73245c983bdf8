"""The keys study's report — trained agents beside the random and oracle policies on the same episodes, the table
beside the paper's, the class-wise plot, the embodied check — and loading a run's checkpoints for jaxnav.eval."""

import dataclasses
from pathlib import Path

import jax

from jaxnav import checkpoint
from jaxnav.config import from_dict
from jaxnav.spec import SceneSpec
from jaxnav.tasks.keys import embodied
from jaxnav.tasks.keys import study as ks
from jaxnav.tasks.keys.config import KeysConfig
from jaxnav.tasks.keys.plots import keys_classwise, keys_table


def report(cfg: KeysConfig, spec: SceneSpec, trained: dict, key, out: Path) -> dict:
  """Scores {name: (params, houses)} and the random and oracle baselines on the same episodes; writes the
  table and class-wise plot to `out`; returns summary.json's body."""
  houses = next(iter(trained.values()))[1]  # every variant trained on the same houses (same key)
  results = ks.make_evaluate(cfg, spec)(key, {name: p for name, (p, _) in trained.items()}, houses)
  summary = ks.summarise(results)
  summary["random_analytic"] = ks.random_expectation(key, cfg, spec)
  summary["classwise"] = ks.classwise(results, spec, cfg)
  if cfg.embodied_episodes:
    summary["embodied"] = embodied.evaluate(
      cfg, spec, {n: p for n, (p, _) in trained.items()}, jax.random.fold_in(key, len(ks.SPLITS))
    )
  (out / "table.md").write_text(keys_table(summary, ks.PAPER))
  keys_classwise(summary["classwise"], out / "classwise.png")
  print((out / "table.md").read_text())
  return summary


def load(path: Path, spec: SceneSpec):
  """(KeysConfig, {name: (params, houses)}, seed) from a run directory or one checkpoint file."""
  files = sorted((path / "checkpoints").glob("*.npz"), key=lambda f: f.stem != "gcn") if path.is_dir() else [path]
  if not files:
    raise checkpoint.CheckpointError(f"{path}: no checkpoints/*.npz in this run directory")
  trained, cfg, seed = {}, None, None
  for f in files:
    meta = checkpoint.read_meta(f)
    if meta.get("task") != "keys" or meta.get("meta"):
      what = f"{meta.get('task')!r}" + (f" with --meta {meta['meta']}" if meta.get("meta") else "")
      raise checkpoint.CheckpointError(f"{f}: a checkpoint of task {what}, not the keys study")
    try:
      c = from_dict(KeysConfig, meta["config"])
    except (KeyError, TypeError) as e:
      raise checkpoint.CheckpointError(f"{f}: its config does not fit this version of jaxnav ({e})") from None
    if cfg is not None and c != cfg:
      raise checkpoint.CheckpointError(f"{f}: trained with another config than {files[0]}")
    cfg, seed = c, meta.get("seed")
    like = jax.eval_shape(ks.make_train(c, spec), jax.random.key(0))
    tree, _ = checkpoint.load(f, {"params": like[0], "houses": like[1]})
    trained[meta.get("policy", f.stem)] = tree["params"], tree["houses"]
  return cfg, trained, seed


def evaluate(loaded, spec: SceneSpec, episodes, seed, out: Path):
  """jaxnav.eval's step: re-scores loaded checkpoints with `episodes` per agent and split (default: the run's,
  or the default budget for a train-only run) -> (summary, output files)."""
  cfg, trained, run_seed = loaded
  cfg = dataclasses.replace(cfg, eval_episodes=episodes or cfg.eval_episodes or KeysConfig().eval_episodes)
  seed = seed if seed is not None else (run_seed or 0)
  print(
    f"jaxnav.eval: {', '.join(trained)} ({cfg.agents} agents, {cfg.eval_episodes} episodes per split) -> {out}",
    flush=True,
  )
  summary = report(cfg, spec, trained, jax.random.split(jax.random.key(seed))[1], out)
  summary["run"] = {
    "agents": cfg.agents,
    "eval_episodes": cfg.eval_episodes,
    "seed": seed,
    "config": dataclasses.asdict(cfg),
  }
  return summary, ["table.md", "classwise.png"]
