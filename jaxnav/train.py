"""Training CLI: `python -m jaxnav.train [--task T] [--meta M] [flags]`; `--task T --help` lists task T's flags.

With no flags: the main job, an MGRL graph-prior actor-critic trained with PPO in the batched MJX houses and
scored against random on unseen houses (one seed, minutes). Every run writes DIR/config.json and DIR/summary.json
(plus the task's plots, tables and video) and says where they went.
"""

import argparse
import contextlib
import dataclasses
import json
import sys
from pathlib import Path

from jaxnav import devices
from jaxnav.checkpoint import CheckpointError
from jaxnav.config import (
  ArgumentParser,
  add_compile_cache_flags,
  add_flags,
  build,
  check_minimums,
  enable_compile_cache,
  flag,
  read_recipe,
)
from jaxnav.fit import NONFINITE_EXIT, Stopped, stop_signals
from jaxnav.progress import RunLog
from jaxnav.spec import SpecError, load_spec
from jaxnav.tasks import TASKS
from jaxnav.workflow import Job, RunConfig, check_resume, resumed_defaults, run_dir, write_config

PROG = "python -m jaxnav.train"


def names() -> list:
  """The registered task names (read at parse time: a test may register one)."""
  return sorted({name for name, _ in TASKS})


def fail(message: str):
  print(f"{PROG}: error: {message}", file=sys.stderr)
  raise SystemExit(2)


def saved_config(resume: str) -> dict:
  """A run directory's config.json (flags and resolved config), or exit 2 naming the problem."""
  try:
    saved = json.loads((Path(resume) / "config.json").read_text())
  except FileNotFoundError:
    fail(f"--resume {resume}: no config.json there (not a jaxnav.train run directory)")
  except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
    fail(f"--resume {resume}: unreadable config.json ({e})")
  return saved if isinstance(saved, dict) else {}


def choose(argv):
  """(task, meta, Study, --resume DIR, DIR's config.json or {}) of this command: the task from its flags first,
  then the recipe's, then the resumed run's."""
  pre = ArgumentParser(prog=PROG, add_help=False)
  for name in ("--task", "--meta", "--config", "--resume"):
    pre.add_argument(name)
  known, _ = pre.parse_known_args(argv)
  resumed = saved_config(known.resume) if known.resume else {}
  saved = read_recipe(known.config, fail) if known.config else resumed
  task, meta = known.task or saved.get("task") or "objnav", known.meta or saved.get("meta") or "none"
  if task not in names():
    fail(f"--task {task!r} is unknown (choose from {', '.join(names())})")
  if (task, meta) not in TASKS:
    metas = ", ".join(m for t, m in TASKS if t == task)
    fail(f"--meta {meta!r} is unknown for --task {task} (choose from {metas})")
  return task, meta, TASKS[task, meta], known.resume, resumed


def parser(name: str, meta: str, task) -> ArgumentParser:
  """Every flag of `python -m jaxnav.train --task name --meta meta`, with its default and help text."""
  p = ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
  p.add_argument("--task", default=name, help=f"task, one of {', '.join(names())} (with --help: its flags)")
  p.add_argument(
    "--meta",
    default=meta,
    help="meta-learning: none, or " + ", ".join(f"{m} (--task {t})" for t, m in TASKS if m != "none"),
  )
  if not task.owns_agent():
    p.add_argument("--agent", default=task.agents[0], help=f"agent, one of {', '.join(task.agents)}")
  p.add_argument("--config", default=None, help="TOML recipe (train/*.toml); flags given here override it")
  add_flags(p, task.config, f"--task {name}" + (f" --meta {meta}" if meta != "none" else "") + " settings")
  add_flags(p, RunConfig, "run control")
  add_compile_cache_flags(p)
  return p


def parse(argv):
  """(task name, Study, args, task config, RunConfig); exit 2 with one line on bad flags."""
  name, meta, task, resume, resumed = choose(argv)
  p = parser(name, meta, task)
  saved = {}
  if resume:  # the run's settings become the defaults; a flag changing one is refused below (task.evaluation's aside)
    actions = {a.dest: a for a in p._actions}
    saved = resumed_defaults(resumed, set(actions), task.owns_agent())
    for k, v in saved.items():  # a None or another type: a config.json of another version
      default = actions[k].default
      if not isinstance(v, (str, type(None)) if default is None else type(default)):  # None: optional, e.g. --spec
        fail(f"--resume {resume}: its config.json was written by another version of jaxnav ({k} = {v!r})")
    p.set_defaults(**saved, devices=resumed.get("devices", 0))  # resumed on the devices it ran on, unless told
  args = p.parse_args(argv)
  if resume:
    changed = [k for k, v in saved.items() if getattr(args, k) != v and k not in task.evaluation]
    if args.config or changed:
      what = "--config" if args.config else f"{flag(changed[0])} {getattr(args, changed[0])}"
      fail(f"--resume {resume}: {what} differs from the run's config.json; a resumed run keeps its config")
    if not task.resumable:
      fail(f"--resume {resume}: --task {name} runs are not resumable")
    args.out, args.overwrite = args.resume, True
  values = vars(args)
  cfg, run = build(task.config, values), build(RunConfig, values)
  try:
    check_minimums(cfg)
    check_minimums(run)
  except ValueError as e:
    fail(str(e))
  if not task.owns_agent() and task.agent_name(args.agent) not in task.agents:
    fail(f"--agent {args.agent!r} is unknown for --task {name} (choose from {', '.join(task.agents)})")
  if run.process_id >= run.num_processes:
    fail(f"--process-id {run.process_id} must be within [0, --num-processes {run.num_processes})")
  sharded = ", ".join(
    f"--task {t}" + (f" --meta {m}" if m != "none" else "")
    for (t, m), x in TASKS.items()
    if x.shards(x.config()) is not None
  )
  shards = task.shards(cfg)
  if run.num_processes > 1 and (not run.out or shards is None):
    fail(f"--num-processes > 1 runs sharded studies ({sharded}) and needs the same --out on every process")
  if run.devices > 1 and shards is None:
    fail(f"--devices shards a study's batch ({sharded}); --task {name} --meta {meta} runs on one device")
  devices.use_host_devices(run.devices or ((task.cpu_devices or devices.cores()) if shards is not None else 1))
  if run.tensorboard:
    try:
      import tensorboardX  # noqa: F401
    except ImportError:
      fail("--tensorboard needs tensorboardX (pip install 'jaxnav[tensorboard]')")
  return name, task, args, cfg, run


def main(argv=None) -> int:
  name, task, args, cfg, run = parse(argv)
  enable_compile_cache(args)
  try:
    if run.num_processes > 1:
      devices.initialize_distributed(run.coordinator, run.num_processes, run.process_id)
    devices.exact_matmuls()
    spec = load_spec(run.spec)
    task.validate(cfg, spec)
    shards = task.shards(cfg)
    if not run.devices:  # every device that splits the batch evenly (config.json records how many)
      run = dataclasses.replace(run, devices=devices.fitting(shards[0]) if shards is not None else 1)
      args.devices = run.devices
    if shards is not None:
      devices.check(run.devices, *shards)
    name_of = f"{name}-{args.agent.replace(',', '+')}"  # a fresh run ('' resumes nothing) drops what one left there
    out = run_dir(run.out, name_of, run.overwrite, devices.is_primary(), run.resume or "")
    if run.resume:
      check_resume(name, task, cfg, run, out)
  except (SpecError, CheckpointError, OSError, ValueError, RuntimeError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  primary = devices.is_primary()
  if primary:
    write_config(out, vars(args), cfg, saved_config(run.resume) if run.resume else None, task.evaluation)
    print(
      f"jaxnav.train: {name} with agent {args.agent}{f' ({args.meta})' if args.meta != 'none' else ''} -> {out}",
      flush=True,
    )
  log = RunLog(out, run.tensorboard) if task.resumable and primary else None
  try:  # a resumable task checkpoints on SIGINT/SIGTERM; any other stops at once
    with stop_signals() if task.resumable else contextlib.nullcontext([]) as stop:
      summary, files = task.train(cfg, Job(name, run, spec, out, log, stop))
  except SpecError as e:  # a setting only the run's own draws can judge (before any training)
    print(f"error: {e}", file=sys.stderr)
    return 2
  except Stopped as e:
    hint = "" if e.code == NONFINITE_EXIT else f"; continue with: {PROG} --resume {out}"
    print(f"stopped: {e} ({out}/resume/){hint}", file=sys.stderr)
    return e.code
  finally:
    if log is not None:
      log.close()
  if summary is None:
    print(f"process {devices.process_index()}: training done; process 0 writes {out}")
    return 0
  (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
  files = (
    ["summary.json", *files]
    + (["metrics.jsonl", "resume/"] if task.resumable else [])
    + ["config.json"]
    + (["tensorboard/"] if run.tensorboard else [])
  )
  print(f"outputs in {out}/: {', '.join(files)}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
