"""Benchmarks, each a ratio measured side by side in one run: `python -m jaxnav.bench {env,collider,keys,objnav,
graph-agents,maml,maml-sinusoid,savn,roomnav,devices}` (one module each; results to --out, the command beside them)."""

import argparse
import importlib
import json
import os
import sys
from pathlib import Path

from jaxnav.config import ArgumentParser

CORES = os.cpu_count() or 1
ALL_DEVICES = "devices to shard the {} over (default 0: every device of the default backend; on a CPU one per core)"
STUDY_DEVICES = (
  "devices to shard the env batch over (default 1: the objnav study's on a CPU, whose one device spreads the batch "
  "over every core; 0: every device of the default backend)"
)
MODULES = {
  "env": "env",
  "collider": "collider",
  "keys": "keys",
  "objnav": "objnav",
  "graph-agents": "graph_agents",
  "maml": "maml",
  "savn": "savn",
  "roomnav": "roomnav",
  "maml-sinusoid": "sinusoid",
  "devices": "devices",
}


def _numbers(kind):
  def parse(text: str) -> tuple:
    try:
      return tuple(kind(x.strip()) for x in text.split(",") if x.strip())
    except ValueError:
      raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of {kind.__name__}s") from None

  parse.__name__ = f"{kind.__name__} list"
  return parse


_ints, _floats, _names = _numbers(int), _numbers(float), _numbers(str)


def command(sub, name: str, help: str, flags: list, repeats=5, spec: bool = True):
  """One benchmark's subcommand: its own `flags` [(flag, type, default, help)], then the shared ones."""
  p = sub.add_parser(name, help=help)
  for flag, kind, default, text in flags:
    p.add_argument(flag, type=kind, default=default, help=text)
  if repeats:
    p.add_argument("--repeats", type=int, default=repeats, help="timed repetitions; the median is reported")
  if spec:
    p.add_argument("--spec", default=None, help="scene spec: a TOML file or a built-in name (default: default)")
  p.add_argument("--json", action="store_true", help="print one JSON object")
  p.add_argument("--out", default=None, help="directory to write the results file into (default: print only)")
  return p


def main(argv=None):
  parser = ArgumentParser(prog="python -m jaxnav.bench", description=__doc__)
  sub = parser.add_subparsers(dest="which", required=True)
  command(
    sub,
    "env",
    "batched MJX env vs MuJoCo C: gymnasium, a lean loop per core, mujoco.batch (physics + semantic observation)",
    [
      ("--batch", int, 1024, "environments in the jitted batch"),
      ("--steps", int, 40, "env steps per timed call"),
      ("--pool", int, 1024, "houses in the auto-reset pool (at least --batch)"),
      ("--c-envs", int, 16, "MuJoCo C environments (gymnasium vector env; split over the lean loop's processes)"),
      ("--c-steps", int, 200, "vector-env steps per timed MuJoCo C run"),
      ("--c-processes", int, CORES, "processes of the lean MuJoCo C loop (default: one per core)"),
      ("--rollout-steps", int, 500, "physics steps per mujoco.rollout trajectory"),
      ("--devices", int, 0, ALL_DEVICES.format("batch")),
      (
        "--batch-rows",
        _ints,
        (1024, 8192, 65536),
        "batch sizes the jitted scan is also timed at on one device, after the rounds ('': none)",
      ),
    ],
  )
  command(
    sub,
    "collider",
    "MJX's env step with the analytic sphere-box collider vs mujoco-mjx's sphere-convex; each one against MuJoCo C",
    [
      ("--batch", int, 1024, "environments in the jitted batch"),
      ("--steps", int, 40, "env steps per timed call"),
      ("--pool", int, 1024, "houses in the auto-reset pool (at least --batch)"),
      ("--episodes", int, 16, "whole episodes compared with MuJoCo C"),
      ("--devices", int, 0, ALL_DEVICES.format("batch")),
    ],
  )
  command(
    sub,
    "keys",
    "keys-study training (200 GCN agents, REINFORCE) vs PyTorch loop and torch.func",
    [
      ("--models", int, 20, "placement models"),
      ("--inits", int, 10, "initialisations per model"),
      ("--episodes", int, 200, "jaxnav: episodes per agent per timed call"),
      ("--maps", int, 32, "pre-sampled maps per placement model"),
      ("--torch-loop-episodes", int, 3, "PyTorch loop: episodes per agent per timed run"),
      ("--torch-vmap-episodes", int, 20, "torch.func: episodes per agent per timed run"),
      ("--devices", int, 1, "host CPU devices to shard the agents over"),
    ],
  )
  command(
    sub,
    "objnav",
    "PPO training in env steps/s, feed-forward and the study's LSTM: jaxnav's trainer vs its env alone, brax's PPO "
    "(also network for network) and PyTorch",
    [
      ("--batch", int, 128, "envs per PPO update (the objnav study's; jaxnav, brax; split over the PyTorch processes)"),
      ("--rollout", int, 20, "env steps per rollout (T)"),
      ("--updates", int, 5, "jaxnav: PPO updates per timed jitted chunk (brax: training steps per timed epoch)"),
      ("--torch-updates", int, 1, "PyTorch: PPO updates per process per timed round"),
      (
        "--torch-processes",
        int,
        CORES,
        "PyTorch: single-threaded processes, each its own agent (default: one per core)",
      ),
      ("--rounds", int, 3, "interleaved timing rounds (and brax's timed epochs)"),
      ("--pool", int, 8192, "jaxnav's training tasks (houses the auto-reset draws from; the study's)"),
      ("--devices", int, 1, STUDY_DEVICES),
    ],
    repeats=0,
  )
  command(
    sub,
    "graph-agents",
    "training env steps/s of each graph agent vs the plain network (A2C or PPO); the GTN layer vs PyTorch",
    [
      ("--algo", str, "ppo", "the training algorithm timed: a2c or ppo (the recipe's)"),
      ("--target", str, "match", "how the target enters the network: word, cosine, one-hot or match"),
      (
        "--agents",
        _names,
        ("plain", "gcn_input", "gtn_critic", "gtn_input", "gtn_policy", "mgrl", "mgrl_graph_only"),
        "agents to time, comma-separated (plain among them: the reference)",
      ),
      ("--batch", int, 128, "envs per seed (the recipe's)"),
      ("--rollout", int, 20, "env steps per rollout (T)"),
      ("--seeds", int, 4, "seeds trained together (the recipe's)"),
      ("--updates", int, 5, "updates per timed jitted chunk"),
      ("--rounds", int, 3, "interleaved timing rounds"),
      ("--gtn-repeats", int, 10, "interleaved rounds of the GTN layer's timing"),
      ("--pool", int, 256, "training tasks (houses the auto-reset draws from)"),
      ("--devices", int, 1, STUDY_DEVICES),
    ],
    repeats=0,
  )
  command(
    sub,
    "savn",
    "SAVN meta-training episodes/s: jaxnav vs allenai/savn's PyTorch loop and torch.func",
    [
      ("--batch", int, 64, "episodes per meta-update (jaxnav, torch.func; split over the PyTorch processes)"),
      ("--horizon", int, 100, "steps per episode at most (the SAVN recipe's training horizon)"),
      (
        "--done-bias",
        float,
        -4.0,
        "the start's Done logit bias on every side: episodes as long as the recipe's navigating start's",
      ),
      ("--short-horizon", int, 60, "horizon of the second row, a fresh network's 4-step episodes (0: skip it)"),
      ("--updates", int, 2, "jaxnav: meta-updates per timed jitted chunk"),
      ("--torch-loop-episodes", int, 4, "PyTorch loop: episodes per process per timed round"),
      ("--torch-vmap-updates", int, 1, "torch.func: batched updates per process per timed round"),
      ("--torch-processes", int, CORES, "PyTorch: single-threaded processes (default: one per core)"),
      ("--rounds", int, 3, "interleaved timing rounds"),
      ("--pool", int, 256, "training tasks (houses the episodes start in)"),
    ],
    repeats=0,
  )
  command(
    sub,
    "roomnav",
    "BRM-guided RoomNav episodes/s at the graph level: jaxnav vmapped vs numpy per episode",
    [
      ("--episodes", int, 8192, "jaxnav: episodes per timed call"),
      ("--numpy-episodes", int, 200, "numpy: episodes per process per timed round"),
      ("--processes", int, CORES, "numpy: processes, one per core"),
      ("--horizon", int, 1000, "H: env steps per episode"),
      ("--exploration-steps", int, 30, "N: steps per sub-task"),
      ("--rounds", int, 5, "interleaved timing rounds"),
    ],
    repeats=0,
  )
  command(
    sub,
    "maml-sinusoid",
    "Finn et al.'s 10-shot sinusoid regression: MAML vs a pre-trained MLP",
    [
      ("--iterations", int, 70000, "outer steps (MAML) and pre-training steps"),
      ("--eval-tasks", int, 600, "test tasks"),
      ("--seed", int, 0, "random seed"),
    ],
    repeats=0,
    spec=False,
  )
  command(
    sub,
    "maml",
    "keys-task MAML: meta-update time vmapped vs a loop over tasks; vmapped grid search",
    [
      ("--meta-batches", _ints, (1, 8, 32, 128), "meta-batch sizes, comma-separated"),
      ("--trajectories", int, 10, "K episodes per inner step and outer loss"),
      ("--grid-alpha", _floats, (0.25, 0.5, 1.0), "inner step sizes of the grid"),
      ("--grid-beta", _floats, (5e-4, 1e-3), "outer Adam rates of the grid"),
      ("--grid-n", _ints, (25, 50, 100), "outer-update counts N of the grid (increasing)"),
      ("--grid-meta-batch", int, 4, "tasks per outer update in the grid search"),
      ("--grid-val-tasks", int, 8, "validation tasks (unseen models) scoring the grid"),
      ("--seed", int, 0, "random seed"),
    ],
  )
  d = command(
    sub,
    "devices",
    "keys-study training chunks on 1 vs N host devices (agents sharded)",
    [
      ("--devices", int, 2, "N: the sharded run's host devices"),
      ("--models", int, 20, "placement models"),
      ("--inits", int, 10, "initialisations per model"),
      ("--chunk", int, 25, "updates per timed jitted chunk (jaxnav.train's --log-every)"),
      ("--rounds", int, 3, "alternating 1-device / N-device worker rounds"),
    ],
    repeats=3,
  )
  d.add_argument("--worker", type=int, default=0, help=argparse.SUPPRESS)  # internal: one device count's process
  args = parser.parse_args(argv)
  for name in (
    "batch",
    "steps",
    "pool",
    "c_envs",
    "c_steps",
    "c_processes",
    "rollout_steps",
    "repeats",
    "models",
    "inits",
    "episodes",
    "maps",
    "torch_loop_episodes",
    "torch_vmap_episodes",
    "iterations",
    "eval_tasks",
    "trajectories",
    "grid_meta_batch",
    "grid_val_tasks",
    "chunk",
    "rounds",
    "rollout",
    "updates",
    "torch_updates",
    "torch_processes",
    "seeds",
    "gtn_repeats",
    "horizon",
    "torch_vmap_updates",
    "numpy_episodes",
    "processes",
    "exploration_steps",
  ):
    if getattr(args, name, 1) < 1:
      parser.exit(2, f"bench: --{name.replace('_', '-')} must be at least 1\n")
  if getattr(args, "devices", 0) < 0:
    parser.exit(2, "bench: --devices must be at least 0 (0: every device)\n")
  if args.which == "env" and args.c_envs < args.c_processes:
    parser.exit(
      2, f"bench: --c-envs {args.c_envs} leaves some of the {args.c_processes} --c-processes without an env\n"
    )
  every_device = getattr(args, "devices", None) == 0
  host_devices = CORES if every_device else getattr(args, "devices", 1)
  if host_devices > 1 and args.which != "devices":  # before jax initialises its backend (a no-op on a GPU)
    os.environ["XLA_FLAGS"] = (
      os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={host_devices}"
    )
  if args.which == "roomnav" and args.numpy_episodes * args.processes > args.episodes:
    parser.exit(2, "bench: --numpy-episodes x --processes must not exceed --episodes (the peer plays jaxnav's)\n")
  if args.which == "maml" and (
    list(args.grid_n) != sorted(set(args.grid_n)) or min(args.meta_batches + args.grid_n) < 1
  ):
    parser.exit(2, "bench: --grid-n must be increasing positive counts and --meta-batches positive\n")
  if args.which == "devices" and (args.devices < 2 or (args.models * args.inits) % args.devices):
    parser.exit(
      2, f"bench: devices compares 1 with --devices N >= 2 that divides the {args.models * args.inits} agents\n"
    )
  # imported only now: XLA_FLAGS (--devices) must be set before jax starts its backend
  import jax

  from jaxnav.devices import exact_matmuls
  from jaxnav.spec import SpecError

  exact_matmuls()
  if every_device:
    args.devices = jax.device_count()

  try:
    result = importlib.import_module(f"jaxnav.bench.{MODULES[args.which]}").run(args)
  except SpecError as e:
    parser.exit(2, f"bench: {e}\n")
  result["command"] = "python -m jaxnav.bench " + " ".join(argv if argv is not None else sys.argv[1:])
  result["platform"] = platform()
  if args.out:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    default = sub.choices[args.which].get_default("devices")
    told = getattr(args, "devices", default) != default and not every_device and args.which != "devices"
    suffix = f"_{args.devices}dev" if told else ""
    (out / f"{args.which.replace('-', '_')}{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
  print(json.dumps(result) if args.json else json.dumps(result, indent=2))


def platform() -> dict:
  """What the bench ran on: jax's backend, its devices' kind and count, and the host's CPUs."""
  import jax

  return {
    "backend": jax.default_backend(),
    "device_kind": jax.devices()[0].device_kind,
    "devices": jax.device_count(),
    "cpus": os.cpu_count(),
  }


if __name__ == "__main__":
  main()
