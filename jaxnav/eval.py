"""Evaluation CLI: `python -m jaxnav.eval --task keys --checkpoint RUN_DIR_OR_FILE` re-scores trained agents.

Writes DIR/summary.json (per split and policy: success and steps, mean and std), DIR/table.md beside seed 000's
tables, and DIR/classwise.png (success per target class, seed 000 Fig. 6). `keys_report` is the same step at the
end of `jaxnav.train --task keys`.
"""
import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from jaxnav.cli import ArgumentParser, add_compile_cache_flags, enable_compile_cache


def keys_report(cfg, spec, trained: dict, key, out: Path) -> dict:
  """Scores {name: (params, houses)} and the random and oracle baselines on the same episodes; writes the
  table and class-wise plot to `out`; returns summary.json's body."""
  import jax
  from jaxnav import keys_study as ks
  from jaxnav.plots import keys_classwise, keys_table

  houses = next(iter(trained.values()))[1]  # every variant trained on the same houses (same key)
  results = ks.make_evaluate(cfg, spec)(key, {name: p for name, (p, _) in trained.items()}, houses)
  summary = ks.summarise(results)
  summary["random_analytic"] = ks.random_expectation(key, cfg, spec)
  summary["classwise"] = ks.classwise(results, spec, cfg)
  if cfg.embodied_episodes:
    from jaxnav import keys_embodied
    summary["embodied"] = keys_embodied.evaluate(cfg, spec, {n: p for n, (p, _) in trained.items()},
                                                 jax.random.fold_in(key, len(ks.SPLITS)))
  (out / "table.md").write_text(keys_table(summary, ks.PAPER))
  keys_classwise(summary["classwise"], out / "classwise.png")
  print((out / "table.md").read_text())
  return summary


def keys_checkpoints(path: Path, spec):
  """(KeysConfig, {name: (params, houses)}, seed) from a run directory or one checkpoint file."""
  import jax
  from jaxnav import checkpoint
  from jaxnav import keys_study as ks

  files = sorted((path / "checkpoints").glob("*.npz"), key=lambda f: f.stem != "gcn") if path.is_dir() else [path]
  if not files:
    raise checkpoint.CheckpointError(f"{path}: no checkpoints/*.npz in this run directory")
  trained, cfg, seed = {}, None, None
  for f in files:
    meta = checkpoint.read_meta(f)
    if meta.get("task") != "keys":
      raise checkpoint.CheckpointError(f"{f}: a checkpoint of task {meta.get('task')!r}, not keys")
    try:
      c = ks.KeysConfig(**{**meta["config"], "held_out_targets": tuple(meta["config"]["held_out_targets"])})
    except (KeyError, TypeError) as e:
      raise checkpoint.CheckpointError(f"{f}: its config does not fit this version of jaxnav ({e})") from None
    c_plain = dataclasses.replace(c, pretrain_steps=0)
    if cfg is not None and c_plain != cfg:
      raise checkpoint.CheckpointError(f"{f}: trained with another config than {files[0]}")
    cfg, seed = c_plain, meta.get("seed")
    like = jax.eval_shape(ks.make_train(c, spec), jax.random.key(0))
    tree, _ = checkpoint.load(f, {"params": like[0], "houses": like[1]})
    trained[meta.get("policy", f.stem)] = tree["params"], tree["houses"]
  return cfg, trained, seed


def parse(argv):
  p = ArgumentParser(prog="python -m jaxnav.eval", description=__doc__,
                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
  p.add_argument("--task", default="keys", help="task, one of: keys")
  p.add_argument("--checkpoint", required=True, help="a run directory of jaxnav.train, or one checkpoint .npz")
  p.add_argument("--eval-episodes", type=int, default=None, help="episodes per agent, split and policy "
                 "(default: the training run's)")
  p.add_argument("--seed", type=int, default=None, help="evaluation seed (default: the training run's)")
  p.add_argument("--spec", default=None, help="scene spec TOML the agents were trained on (default: built-in)")
  p.add_argument("--out", default=None, help="output directory (default: runs/eval-<task>-<time>)")
  p.add_argument("--overwrite", action="store_true", help="allow writing into an existing non-empty directory")
  add_compile_cache_flags(p)
  args = p.parse_args(argv)
  if args.task != "keys":
    p.exit(2, f"error: --task {args.task!r} has no evaluation yet (choose from keys)\n")
  if args.eval_episodes is not None and args.eval_episodes < 1:
    p.exit(2, f"error: --eval-episodes must be at least 1, got {args.eval_episodes}\n")
  return args


def main(argv=None) -> int:
  args = parse(argv)
  enable_compile_cache(args)
  from jaxnav.checkpoint import CheckpointError
  from jaxnav.spec import SpecError, load_spec
  from jaxnav.train import run_dir
  try:
    spec = load_spec(args.spec)
    cfg, trained, seed = keys_checkpoints(Path(args.checkpoint), spec)
    # a train-only run (--eval-episodes 0) is scored with the default budget unless told otherwise
    cfg = dataclasses.replace(cfg, eval_episodes=args.eval_episodes or cfg.eval_episodes or
                              type(cfg)().eval_episodes)
    args.out = args.out or str(Path("runs") / f"eval-{args.task}-{time.strftime('%Y%m%d-%H%M%S')}")
    out = run_dir(args)
  except (SpecError, CheckpointError, OSError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  import jax
  seed = args.seed if args.seed is not None else (seed or 0)
  print(f"jaxnav.eval: {', '.join(trained)} from {args.checkpoint} ({cfg.agents} agents, {cfg.eval_episodes} "
        f"episodes per split) -> {out}", flush=True)
  summary = keys_report(cfg, spec, trained, jax.random.split(jax.random.key(seed))[1], out)
  summary["run"] = {"checkpoint": str(args.checkpoint), "agents": cfg.agents, "eval_episodes": cfg.eval_episodes,
                    "seed": seed}
  (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
  (out / "config.json").write_text(json.dumps({**vars(args), "keys": dataclasses.asdict(cfg)}, indent=2) + "\n")
  print(f"outputs: {out}/summary.json, {out}/table.md, {out}/classwise.png, {out}/config.json")
  return 0


if __name__ == "__main__":
  sys.exit(main())
