"""Evaluation CLI: `python -m jaxnav.eval --task T [--meta M] --checkpoint RUN_DIR_OR_FILE` re-scores trained agents.

Writes DIR/summary.json, the task's tables and plots (keys: table.md beside the paper's tables, classwise.png),
and DIR/config.json; the same report as at the end of `jaxnav.train`.
"""

import argparse
import json
import sys
from pathlib import Path

from jaxnav import devices
from jaxnav.checkpoint import CheckpointError
from jaxnav.config import (
  ArgumentParser,
  add_compile_cache_flags,
  check_minimums,
  enable_compile_cache,
  flag,
  flat_fields,
  with_field,
)
from jaxnav.spec import SpecError, load_spec
from jaxnav.tasks import TASKS
from jaxnav.workflow import run_dir

SCORED = sorted({name for (name, meta), task in TASKS.items() if task.scored})


def parse(argv):
  p = ArgumentParser(
    prog="python -m jaxnav.eval", description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter
  )
  p.add_argument(
    "--task", default=None, help=f"task, one of: {', '.join(SCORED)} (default: the run directory's, else objnav)"
  )
  p.add_argument(
    "--meta",
    default=None,
    help="the meta-learning the run used: none, or "
    + ", ".join(sorted({m for (_, m), t in TASKS.items() if m != "none" and t.scored}))
    + " (default: the run directory's, else none)",
  )
  p.add_argument("--checkpoint", required=True, help="a run directory of jaxnav.train, or one checkpoint .npz")
  p.add_argument(
    "--eval-episodes",
    type=int,
    default=None,
    help="episodes per agent, split and policy (default: the training run's)",
  )
  p.add_argument("--seed", type=int, default=None, help="evaluation seed (default: the training run's)")
  for name, (field, tasks) in rescoring_fields().items():  # the run's settings a new scoring may change
    kind = field.type if field.type in (int, float) else str
    help = f"{field.metadata.get('help') or name} ({', '.join(tasks)}; default: the run's)"
    p.add_argument(flag(name), type=kind, default=None, help=help.replace("%", "%%"))
  p.add_argument("--spec", default=None, help="scene spec the agents were trained on: a file or a built-in name")
  p.add_argument("--benchmark", default=None, help="score on a frozen benchmark's stored episodes (e.g. objnav-v1)")
  p.add_argument("--benchmark-split", default="test", help="--benchmark: the split, val or test")
  p.add_argument("--policy", default=None, choices=("greedy", "sampled"), help="--benchmark: how agents act")
  p.add_argument("--out", default=None, help="output directory (default: runs/eval-<task>-<time>)")
  p.add_argument("--overwrite", action="store_true", help="allow writing into an existing non-empty directory")
  add_compile_cache_flags(p)
  args = p.parse_args(argv)
  made = run_settings(Path(args.checkpoint))
  args.task, args.meta = args.task or made.get("task", "objnav"), args.meta or made.get("meta", "none")
  if args.task not in SCORED:
    p.exit(2, f"error: --task {args.task!r} has no evaluation yet (choose from {', '.join(SCORED)})\n")
  task = TASKS.get((args.task, args.meta))
  if task is None or not task.scored:
    metas = ", ".join(m for (t, m), x in TASKS.items() if t == args.task and x.scored)
    p.exit(2, f"error: --meta {args.meta!r} has no evaluation for --task {args.task} (choose from {metas})\n")
  if args.eval_episodes is not None and args.eval_episodes < 1:
    p.exit(2, f"error: --eval-episodes must be at least 1, got {args.eval_episodes}\n")
  return args


def run_settings(checkpoint: Path) -> dict:
  """The config.json of a jaxnav.train run directory ({} for a checkpoint file, or one that cannot be read: the
  loader names the problem)."""
  try:
    saved = json.loads((checkpoint / "config.json").read_text())
  except (OSError, UnicodeDecodeError, json.JSONDecodeError):
    return {}
  return saved if isinstance(saved, dict) else {}


def rescoring_fields() -> dict:
  """{name: (its config field, the tasks whose config has it)} of the settings in WHY."""
  out = {}
  for (task, _), study in TASKS.items():
    for field, _ in flat_fields(study.config):
      if field.name in WHY:
        out.setdefault(field.name, (field, []))[1].append(task)
  return {name: (field, sorted(set(tasks))) for name, (field, tasks) in out.items()}


WHY = {  # the settings jaxnav.eval may change, and what a task without one lacks
  "unseen_seed": "has no unseen houses to move",
  "min_moves": "has no minimum distance",
  "splits": "has no such splits",
  "video": "has no episode video",
}


def overridden(cfg, task: str, **values):
  """The run's config with the evaluation settings given (None: the run's); SpecError naming a flag the task has no
  setting for, or a value below its least."""
  for name, value in values.items():
    if value is None:
      continue
    try:
      cfg = with_field(cfg, name, tuple(value.split(",")) if name == "splits" else value)
    except KeyError:
      raise SpecError(f"{flag(name)}: --task {task} {WHY[name]}") from None
  try:
    check_minimums(cfg)
  except ValueError as e:
    raise SpecError(str(e)) from None
  return cfg


def benchmark_main(args, argv) -> int:
  """--benchmark: every agent of the run on the benchmark's stored episodes, one results row each."""
  from jaxnav import benchmark

  out = None
  try:
    benchmark.load(args.benchmark, args.benchmark_split)  # names an unknown benchmark or split
    task = args.benchmark.split("-")[0]
    if (args.task, args.meta) != (task, "none"):
      raise SpecError(f"--benchmark {args.benchmark} scores {task} runs without meta-learning, not --task {args.task}")
    given = [flag(k) for k in ("eval_episodes", "seed", *WHY) if getattr(args, k) is not None]
    if given:
      raise SpecError(f"{given[0]} does not apply to --benchmark: its episodes, seeds and houses are fixed")
    out = run_dir(args.out, f"benchmark-{args.benchmark}", args.overwrite)
    files = benchmark.score_checkpoint(
      args.benchmark,
      Path(args.checkpoint),
      args.benchmark_split,
      args.policy or {"roomnav": "sampled"}.get(task, "greedy"),  # as roomnav's policies were trained
      args.spec,
      out,
      ["-m", "jaxnav.eval"] + argv,
    )
  except (SpecError, CheckpointError, OSError) as e:
    if out is not None and out.is_dir() and not any(out.iterdir()):
      out.rmdir()  # made for this run, left empty
    print(f"error: {e}", file=sys.stderr)
    return 2
  print(f"wrote {', '.join(map(str, files))}")
  return 0


def main(argv=None) -> int:
  argv = sys.argv[1:] if argv is None else argv
  args = parse(argv)
  enable_compile_cache(args)
  devices.exact_matmuls()
  if args.benchmark:
    return benchmark_main(args, argv)
  task = TASKS[args.task, args.meta]
  try:
    spec = load_spec(args.spec)
    trained = task.load(Path(args.checkpoint), spec)
    settings = {
      "unseen_seed": args.unseen_seed,
      "min_moves": args.min_moves,
      "splits": args.splits,
      "video": args.video,
    }
    if any(v is not None for v in settings.values()):
      trained = (overridden(trained[0], args.task, **settings), *trained[1:])
      task.validate(trained[0], spec)
    out = run_dir(args.out, f"eval-{args.task}", args.overwrite)
  except (SpecError, CheckpointError, OSError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  summary, files = task.score(trained, spec, args.eval_episodes, args.seed, out)
  summary["run"]["checkpoint"] = str(args.checkpoint)
  (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
  (out / "config.json").write_text(
    json.dumps({**vars(args), "resolved": summary["run"].get("config")}, indent=2) + "\n"
  )
  print(f"outputs in {out}/: summary.json, {', '.join(files)}, config.json")
  return 0


if __name__ == "__main__":
  sys.exit(main())
