"""Frozen benchmarks: fixed episode sets shipped with jaxnav, scored for any policy.

  import jaxnav.benchmark as b
  row = b.evaluate(lambda obs: 0, "objnav-v1")          # any callable: one gymnasium observation -> an action
  row = b.evaluate(lambda obs: model.predict(obs, deterministic=True)[0], "objnav-v1", batched=True)  # e.g. SB3

`python -m jaxnav.eval --benchmark objnav-v1 --checkpoint RUN` scores a jaxnav run's agents;
`python -m jaxnav.benchmark random|table|check|freeze NAME` scores the random policy, writes the results table
from the committed rows, checks the stored houses against today's generator, or freezes a new version.
"""

import json
import shlex
import sys
from pathlib import Path

from jaxnav import frozen
from jaxnav.checkpoint import CheckpointError
from jaxnav.config import ArgumentParser
from jaxnav.spec import SpecError

ROWS = Path("eval/benchmark")  # the committed results rows, one folder per benchmark, and its table beside it


def _module(name: str):
  """The task module that holds benchmark `name` (its task is the part before the version)."""
  from jaxnav.tasks import BENCHMARKS

  task = name.split("-")[0]
  if task not in BENCHMARKS:
    raise SpecError(f"no benchmark {name!r} (there are benchmarks of: {', '.join(BENCHMARKS)})")
  return BENCHMARKS[task]


def load(name: str, split: str = "test"):
  """The stored episodes of a split, checked against the manifest's hashes: the task's EpisodeSet (objnav: tasks,
  facts, layout seeds, spec, key; roomnav: tasks, doors, bins, metres, bin shares, layout seeds, spec, protocol)."""
  return _module(name).load(name, split)


def evaluate(policy, name: str = "objnav-v1", split: str = "test", batched: bool = False, agent="callable", **extra):
  """The results row (a dict: metrics with 95 % intervals, outcomes per episode, code version) of `policy` on the
  stored episodes of `split`. `policy(obs) -> action` takes one observation in the gymnasium env's format
  (jaxnav/ObjectNav-v0's observation space) and returns an action index; `batched=True`: a dict of (E, ...)
  arrays -> (E,) actions. It is called once per env step for every episode together; it keeps no episode state
  (a recurrent foreign policy is not scored yet). `extra` (e.g. command=...) is stored in the row. ValueError
  naming a bad action; SpecError for a benchmark that scores jaxnav runs only (roomnav-v1)."""
  module = _module(name)
  if not hasattr(module, "evaluate"):
    raise SpecError(f"{name} scores jaxnav runs only (python -m jaxnav.eval --benchmark {name} --checkpoint RUN)")
  return module.evaluate(policy, name, split, batched, agent, **extra)


def write_rows(rows: list, out: Path) -> list:
  """Each row as out/<agent>-<split>.json; the files."""
  files = []
  for row in rows:
    path = out / f"{row['agent']}-{row['split']}.json"
    path.write_text(json.dumps(row, indent=1) + "\n")
    files.append(path)
  return files


def read_rows(folder: Path, name: str) -> list:
  """The results rows of benchmark `name` under `folder` (any depth)."""
  rows = []
  for path in sorted(Path(folder).rglob("*.json")):
    row = json.loads(path.read_text())
    if isinstance(row, dict) and row.get("benchmark") == name:
      rows.append(row)
  return rows


def score_checkpoint(name: str, checkpoint: Path, split: str, mode: str, spec, out: Path, argv) -> list:
  """jaxnav.eval --benchmark: the rows of every agent of a run, written to `out`; the files."""
  rows = _module(name).score_run(checkpoint, name, split, mode, spec, source=str(checkpoint), command=command(argv))
  for row in rows:
    seeds = f"{row['seeds']} seed{'s' * (row['seeds'] != 1)}"
    print(f"[{name}] {row['agent']} ({row['policy']}, {seeds}): {summary_line(row)}", flush=True)
  return write_rows(rows, out)


def command(argv) -> str:
  """The command line that made a row, as a user would type it: python and its arguments."""
  return " ".join(["python", *map(shlex.quote, argv)])


def summary_line(row: dict) -> str:
  """A row's success (and SPL) figures with their 95 % half-widths, in %."""
  m = row["metrics"]
  shown = [k for k in m if k.startswith(("success", "spl")) and not k.endswith("_ci")]
  ci = lambda k: f" ± {100 * m[f'{k}_ci']:.1f}" if m[f"{k}_ci"] is not None else ""  # noqa: E731
  return ", ".join(f"{k} {100 * m[k]:.1f}{ci(k)} %" for k in shown) + f" on {row['split']}"


def main(argv=None) -> int:
  argv = sys.argv[1:] if argv is None else argv
  p = ArgumentParser(prog="python -m jaxnav.benchmark", description=__doc__.split("\n\n")[0])
  sub = p.add_subparsers(dest="command", required=True)
  r = sub.add_parser("random", help="score the uniform random policy (its actions from the benchmark's key)")
  c = sub.add_parser("check", help="check the stored files, and the houses against today's generator")
  t = sub.add_parser("table", help="write the results table from the committed rows")
  f = sub.add_parser("freeze", help="draw and store a new benchmark version (never overwrites one)")
  for s in (r, c, t, f):
    s.add_argument("name", help="the benchmark, e.g. objnav-v1")
  for s in (r, c):
    s.add_argument("--split", default="test", help="the split: val or test")
  r.add_argument("--out", default=None, help="folder for the row (default: eval/benchmark/NAME/random)")
  r.add_argument("--overwrite", action="store_true", help="replace the split's row in --out")
  c.add_argument("--episodes", type=int, default=None, help="houses redrawn from their seeds (default: all)")
  t.add_argument("--rows", default=None, help="folder of results rows (default: eval/benchmark/NAME)")
  t.add_argument("--out", default=None, help="the table (default: eval/benchmark/NAME.md)")
  args = p.parse_args(argv)
  try:
    bench = _module(args.name)
    if args.command == "freeze":
      if args.name not in bench.PROTOCOLS:
        raise SpecError(f"no protocol for {args.name!r} (there are: {', '.join(bench.PROTOCOLS)})")
      print(f"wrote {bench.freeze(bench.PROTOCOLS[args.name])}")
      return 0
    frozen.manifest(args.name)  # names the benchmarks there are
    if args.command == "table":
      rows = read_rows(Path(args.rows or ROWS / args.name), args.name)
      out = Path(args.out or ROWS / f"{args.name}.md")
      if not rows:
        raise SpecError(f"no results rows of {args.name} under {args.rows or ROWS / args.name}")
      out.write_text(bench.table(rows, args.name))
      print(f"wrote {out} ({len(rows)} rows)")
      return 0
    if args.command == "check":
      if args.episodes is not None and args.episodes < 1:
        raise SpecError(f"--episodes must be at least 1, got {args.episodes}")
      episodes = bench.load(args.name, args.split)  # the hashes
      print(f"{args.name} {args.split}: {episodes.layout_seeds.size} episodes load, hashes match the manifest")
      report = bench.regenerate(args.name, args.split, args.episodes)
      same = report["same"] == report["episodes"]
      print(
        f"today's generator: {report['same']} of {report['episodes']} houses as stored"
        + ("" if same else f"; a generator change in {', '.join(report['changed'])} (the stored houses are kept)")
      )
      return 0
    if not hasattr(bench, "random_row"):
      raise SpecError(f"{args.name}'s random baseline plays a trained sub-policy: jaxnav.eval --benchmark scores it")
    bench.load(args.name, args.split)  # names an unknown split
    out = Path(args.out or ROWS / args.name / "random")
    target = out / f"random-{args.split}.json"
    if target.exists() and not args.overwrite:
      raise SpecError(f"{target} exists (pass --overwrite to replace it)")
    out.mkdir(parents=True, exist_ok=True)
  except (SpecError, CheckpointError, OSError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  row = bench.random_row(args.name, args.split, command=command(["-m", "jaxnav.benchmark", *argv]))
  print(f"[{args.name}] random: {summary_line(row)}")
  print(f"wrote {', '.join(map(str, write_rows([row], out)))}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
