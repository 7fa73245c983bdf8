"""Benchmarks, each a ratio measured side by side in one run: `python -m jaxnav.bench {env,keys,maml,maml-sinusoid,
devices}` (one module each; results to --out, the command beside them)."""
import argparse
import importlib
import json
import os
import sys
from pathlib import Path

from jaxnav.config import ArgumentParser

MODULES = {"env": "env", "keys": "keys", "maml": "maml", "maml-sinusoid": "sinusoid", "devices": "devices"}


def _numbers(kind):
  def parse(text: str) -> tuple:
    try:
      return tuple(kind(x) for x in text.split(",") if x.strip())
    except ValueError:
      raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of {kind.__name__}s") from None
  parse.__name__ = f"{kind.__name__} list"
  return parse


_ints, _floats = _numbers(int), _numbers(float)


def main(argv=None):
  parser = ArgumentParser(prog="python -m jaxnav.bench", description=__doc__)
  sub = parser.add_subparsers(dest="which", required=True)
  p = sub.add_parser("env", help="batched MJX env vs MuJoCo C through gymnasium (physics + semantic observation)")
  p.add_argument("--batch", type=int, default=512, help="environments in the jitted batch")
  p.add_argument("--steps", type=int, default=40, help="env steps per timed call")
  p.add_argument("--pool", type=int, default=512, help="houses in the auto-reset pool (at least --batch)")
  p.add_argument("--c-envs", type=int, default=16, help="MuJoCo C environments in the gymnasium vector env")
  p.add_argument("--c-steps", type=int, default=100, help="vector-env steps per timed MuJoCo C run")
  p.add_argument("--rollout-steps", type=int, default=500, help="physics steps per mujoco.rollout trajectory")
  p.add_argument("--repeats", type=int, default=5, help="timed repetitions; the median is reported")
  p.add_argument("--devices", type=int, default=1, help="host CPU devices to shard the batch over")
  p.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  p.add_argument("--json", action="store_true", help="print one JSON object")
  p.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  k = sub.add_parser("keys", help="keys-study training (200 GCN agents, REINFORCE) vs PyTorch loop and torch.func")
  k.add_argument("--models", type=int, default=20, help="placement models")
  k.add_argument("--inits", type=int, default=10, help="initialisations per model")
  k.add_argument("--episodes", type=int, default=200, help="jaxnav: episodes per agent per timed call")
  k.add_argument("--maps", type=int, default=32, help="pre-sampled maps per placement model")
  k.add_argument("--torch-loop-episodes", type=int, default=3, help="PyTorch loop: episodes per agent per timed run")
  k.add_argument("--torch-vmap-episodes", type=int, default=20, help="torch.func: episodes per agent per timed run")
  k.add_argument("--repeats", type=int, default=5, help="timed repetitions; the median is reported")
  k.add_argument("--devices", type=int, default=1, help="host CPU devices to shard the agents over")
  k.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  k.add_argument("--json", action="store_true", help="print one JSON object")
  k.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  m = sub.add_parser("maml-sinusoid", help="Finn et al.'s 10-shot sinusoid regression: MAML vs a pre-trained MLP")
  m.add_argument("--iterations", type=int, default=70000, help="outer steps (MAML) and pre-training steps")
  m.add_argument("--eval-tasks", type=int, default=600, help="test tasks")
  m.add_argument("--seed", type=int, default=0, help="random seed")
  m.add_argument("--json", action="store_true", help="print one JSON object")
  m.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  q = sub.add_parser("maml", help="keys-task MAML: meta-update time vmapped vs a loop over tasks; vmapped grid search")
  q.add_argument("--meta-batches", type=_ints, default=(1, 8, 32, 128), help="meta-batch sizes, comma-separated")
  q.add_argument("--trajectories", type=int, default=10, help="K episodes per inner step and outer loss")
  q.add_argument("--grid-alpha", type=_floats, default=(0.25, 0.5, 1.0), help="inner step sizes of the grid")
  q.add_argument("--grid-beta", type=_floats, default=(5e-4, 1e-3), help="outer Adam rates of the grid")
  q.add_argument("--grid-n", type=_ints, default=(25, 50, 100), help="outer-update counts N of the grid (increasing)")
  q.add_argument("--grid-meta-batch", type=int, default=4, help="tasks per outer update in the grid search")
  q.add_argument("--grid-val-tasks", type=int, default=8, help="validation tasks (unseen models) scoring the grid")
  q.add_argument("--repeats", type=int, default=5, help="timed repetitions; the median is reported")
  q.add_argument("--seed", type=int, default=0, help="random seed")
  q.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  q.add_argument("--json", action="store_true", help="print one JSON object")
  q.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  d = sub.add_parser("devices", help="keys-study training chunks on 1 vs N host devices (agents sharded)")
  d.add_argument("--devices", type=int, default=2, help="N: the sharded run's host devices")
  d.add_argument("--models", type=int, default=20, help="placement models")
  d.add_argument("--inits", type=int, default=10, help="initialisations per model")
  d.add_argument("--chunk", type=int, default=25, help="updates per timed jitted chunk (jaxnav.train's --log-every)")
  d.add_argument("--repeats", type=int, default=3, help="timed chunks per worker")
  d.add_argument("--rounds", type=int, default=3, help="alternating 1-device / N-device worker rounds")
  d.add_argument("--worker", type=int, default=0, help=argparse.SUPPRESS)  # internal: one device count's process
  d.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  d.add_argument("--json", action="store_true", help="print one JSON object")
  d.add_argument("--out", default="eval/bench", help="directory for the results file ('' to skip)")
  args = parser.parse_args(argv)
  for name in ("batch", "steps", "pool", "c_envs", "c_steps", "rollout_steps", "repeats", "devices", "models",
               "inits", "episodes", "maps", "torch_loop_episodes", "torch_vmap_episodes", "iterations", "eval_tasks",
               "trajectories", "grid_meta_batch", "grid_val_tasks", "chunk", "rounds"):
    if getattr(args, name, 1) < 1:
      parser.exit(2, f"bench: --{name.replace('_', '-')} must be at least 1\n")
  if getattr(args, "devices", 1) > 1 and args.which != "devices":  # before jax initialises its backend
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={args.devices}")
  if args.which == "maml" and (list(args.grid_n) != sorted(set(args.grid_n)) or
                              min(args.meta_batches + args.grid_n) < 1):
    parser.exit(2, "bench: --grid-n must be increasing positive counts and --meta-batches positive\n")
  if args.which == "devices" and (args.devices < 2 or (args.models * args.inits) % args.devices):
    parser.exit(2, f"bench: devices compares 1 with --devices N >= 2 that divides the {args.models * args.inits}"
                   " agents\n")
  # imported only now: XLA_FLAGS (--devices) must be set before jax starts its backend
  from jaxnav.spec import SpecError
  try:
    result = importlib.import_module(f"jaxnav.bench.{MODULES[args.which]}").run(args)
  except SpecError as e:
    parser.exit(2, f"bench: {e}\n")
  result["command"] = "python -m jaxnav.bench " + " ".join(argv if argv is not None else sys.argv[1:])
  if args.out:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    suffix = f"_{args.devices}dev" if getattr(args, "devices", 1) > 1 and args.which != "devices" else ""
    (out / f"{args.which.replace('-', '_')}{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
  print(json.dumps(result) if args.json else json.dumps(result, indent=2))


if __name__ == "__main__":
  main()
