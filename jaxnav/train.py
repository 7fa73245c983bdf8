"""Training CLI: `python -m jaxnav.train`. With no flags: a small version of seed 000's keys study (a few minutes).

--task keys: GCN agents trained with REINFORCE on the graph-level search, 8 agents by default; seed 000's
full study is `--models 20 --inits 10`. --task objnav: the random-agent ObjectNav baseline in the MJX env.
Every run writes DIR/config.json and DIR/summary.json (plus plots and tables) and says where they went.
"""
import argparse
import json
import sys
import time
from pathlib import Path

from jaxnav.cli import ArgumentParser
from jaxnav.keys_study import KeysConfig

AGENTS = {"keys": ("gcn",), "objnav": ("random",)}
TASKS = tuple(AGENTS)


def parse(argv):
  p = ArgumentParser(prog="python -m jaxnav.train", description=__doc__,
                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
  p.add_argument("--task", default="keys", help=f"task, one of {', '.join(TASKS)}")
  p.add_argument("--agent", default=None, help="agent (keys: gcn; objnav: random)")
  d = KeysConfig()  # the keys flags' defaults
  keys = p.add_argument_group("keys task (seed 000)")
  keys.add_argument("--models", type=int, default=4, help="hidden placement models (the paper: 20)")
  keys.add_argument("--inits", type=int, default=2, help="initialisations per model (the paper: 10)")
  keys.add_argument("--train-episodes", type=int, default=d.episodes, help="training episodes per agent")
  keys.add_argument("--episodes-per-update", type=int, default=d.episodes_per_update,
                    help="REINFORCE batch per Adam update")
  keys.add_argument("--lr", type=float, default=d.lr, help="Adam learning rate")
  keys.add_argument("--gamma", type=float, default=d.gamma, help="discount of the REINFORCE returns")
  keys.add_argument("--baseline-decay", type=float, default=d.baseline_decay,
                    help="moving-average decay of the per-pick return baseline (0: no baseline)")
  keys.add_argument("--entropy", type=float, default=d.entropy, help="weight of the entropy bonus")
  keys.add_argument("--houses", type=int, default=d.houses, help="training houses per agent")
  keys.add_argument("--held-out-targets", default=",".join(d.held_out_targets),
                    help="comma-separated target classes kept for the unseen_targets split")
  keys.add_argument("--eval-episodes", type=int, default=d.eval_episodes,
                    help="evaluation episodes per agent, split and policy")
  keys.add_argument("--embodied-episodes", type=int, default=d.embodied_episodes,
                    help=f"unseen houses per agent (first {d.embodied_agents} agents) in which the MJX robot drives "
                         "the picks (0: skip)")
  keys.add_argument("--model-seed", type=int, default=d.model_seed,
                    help="placement model k is random_ruleset(spec, seed + k)")
  keys.add_argument("--model-support", default=d.model_support,
                    help="rule set whose target-landmark pairs the placement models keep ('' = random pairs)")
  keys.add_argument("--pretrain-steps", type=int, default=100,
                    help="proxy-task pre-training steps for the gcn_pretrained agents (0: train without only)")
  objnav = p.add_argument_group("objnav task")
  objnav.add_argument("--envs", type=int, default=256, help="environments stepped together in one jitted batch")
  objnav.add_argument("--episodes", type=int, default=512, help="episodes to finish before stopping")
  objnav.add_argument("--chunk", type=int, default=25, help="env steps per jitted call (progress is reported between)")
  p.add_argument("--config", default=None, help="TOML recipe (train/*.toml); flags given here override it")
  p.add_argument("--seed", type=int, default=0, help="random seed")
  p.add_argument("--spec", default=None, help="scene spec TOML (default: built-in)")
  objnav.add_argument("--ruleset", default="keys", help="placement rule set of the spec")
  objnav.add_argument("--maps", type=int, default=3, help="top-down maps of the first houses to draw")
  p.add_argument("--out", default=None, help="run directory (default: runs/<task>-<agent>-<time>)")
  p.add_argument("--overwrite", action="store_true", help="allow writing into an existing non-empty run directory")
  args = p.parse_args(argv)
  if args.task not in TASKS:
    p.exit(2, f"error: --task {args.task!r} is unknown (choose from {', '.join(TASKS)})\n")
  args.agent = args.agent or AGENTS[args.task][0]
  if args.agent not in AGENTS[args.task]:
    p.exit(2, f"error: --agent {args.agent!r} is unknown for --task {args.task} "
              f"(choose from {', '.join(AGENTS[args.task])})\n")
  for name in ("envs", "episodes", "chunk", "models", "inits", "train_episodes", "episodes_per_update", "houses",
               "eval_episodes"):
    if getattr(args, name) < 1:
      p.exit(2, f"error: --{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}\n")
  for name in ("maps", "pretrain_steps", "model_seed", "embodied_episodes"):
    if getattr(args, name) < 0:
      p.exit(2, f"error: --{name.replace('_', '-')} must be at least 0, got {getattr(args, name)}\n")
  return args


def run_dir(args) -> Path:
  out = Path(args.out) if args.out else Path("runs") / f"{args.task}-{args.agent}-{time.strftime('%Y%m%d-%H%M%S')}"
  if out.exists() and any(out.iterdir()) and not args.overwrite:
    raise OSError(f"run directory {out} exists and is not empty (pass --overwrite to reuse it)")
  out.mkdir(parents=True, exist_ok=True)
  probe = out / ".write-test"
  probe.write_text("")
  probe.unlink()
  return out


def random_baseline(args, spec, out: Path) -> dict:
  """Uniformly random actions in the auto-resetting batched MJX env until `episodes` episodes have ended."""
  import jax
  import numpy as np
  from jaxnav.envs.objnav import ObjectNav

  env = ObjectNav(spec, spec.ruleset(args.ruleset))
  b = args.envs
  k_init, key = jax.random.split(jax.random.key(args.seed))
  _, vstate, pool = jax.jit(env.init_batch, static_argnums=(1, 2))(k_init, b, 1024)
  params = vstate.params
  chunk = jax.jit(lambda vstate, key: env.random_rollout(key, vstate, pool, args.chunk, env.num_actions))

  successes, lengths, steps = [], [], 0
  t0 = time.perf_counter()
  while len(lengths) < args.episodes:
    key, k = jax.random.split(key)
    vstate, (done, success, length, _) = chunk(vstate, k)
    done, success, length = map(np.asarray, (done, success, length))
    successes += success[done].tolist()
    lengths += length[done].tolist()
    steps += done.size
    rate = steps / (time.perf_counter() - t0)
    print(f"\r[{min(len(lengths), args.episodes)}/{args.episodes} episodes] {rate:,.0f} env steps/s, "
          f"success {np.mean(successes) if successes else 0:.3f}", end="", flush=True)
  print()
  for i in range(min(args.maps, b)):
    from jaxnav.render import save_map
    one = jax.tree_util.tree_map(lambda x: x[i], params)
    save_map(spec, one.layout, one.geoms, out / f"house_{i}.png",
             title=f"house {i} (target: {spec.target_names[int(one.target)]})")
  successes, lengths = np.array(successes[:args.episodes]), np.array(lengths[:args.episodes])
  return {"task": args.task, "agent": args.agent, "episodes": int(len(lengths)),
          "success_mean": float(successes.mean()), "success_std": float(successes.std()),
          "steps_mean": float(lengths.mean()), "steps_std": float(lengths.std()),
          "env_steps": int(steps), "wall_s": round(time.perf_counter() - t0, 2),
          "env_steps_per_s": round(steps / (time.perf_counter() - t0))}


def keys_config(args, spec):
  """The KeysConfig of the flags, validated against the spec (SpecError naming the flag otherwise)."""
  from jaxnav.keys_study import held_out
  from jaxnav.spec import SpecError
  cfg = KeysConfig(models=args.models, inits=args.inits, episodes=args.train_episodes,
                   episodes_per_update=args.episodes_per_update, lr=args.lr, gamma=args.gamma,
                   baseline_decay=args.baseline_decay, entropy=args.entropy, houses=args.houses,
                   held_out_targets=tuple(t.strip() for t in args.held_out_targets.split(",") if t.strip()),
                   eval_episodes=args.eval_episodes, embodied_episodes=args.embodied_episodes,
                   model_seed=args.model_seed, model_support=args.model_support)
  try:
    held_out(spec, cfg)
  except SpecError as e:
    raise SpecError(f"--held-out-targets: {e}") from None
  if cfg.model_support:
    spec.ruleset(cfg.model_support)
  if cfg.episodes < cfg.episodes_per_update:
    raise SpecError("--train-episodes must be at least --episodes-per-update")
  if not (cfg.lr > 0 and 0 <= cfg.gamma <= 1 and 0 <= cfg.baseline_decay < 1 and cfg.entropy >= 0):
    raise SpecError("--lr must be positive, --gamma within [0, 1], --baseline-decay within [0, 1), --entropy >= 0")
  return cfg


def keys_study(args, cfg, spec, out: Path) -> dict:
  """Trains every agent in one jitted program (without, then with pre-training), saves, evaluates, plots."""
  import dataclasses
  import jax
  import numpy as np
  from jaxnav import checkpoint
  from jaxnav import keys_study as ks
  from jaxnav.eval import keys_report
  from jaxnav.plots import keys_curves, pretraining_curves

  k_train, k_eval = jax.random.split(jax.random.key(args.seed))
  variants = [("gcn", cfg)] + ([("gcn_pretrained", dataclasses.replace(cfg, pretrain_steps=args.pretrain_steps))]
                               if args.pretrain_steps else [])
  trained, curves, timing = {}, {}, {}
  (out / "checkpoints").mkdir(exist_ok=True)
  for name, c in variants:
    print(f"[{name}] training {c.agents} agents x {c.episodes} episodes ({c.updates} updates of "
          f"{c.episodes_per_update}{f', after {c.pretrain_steps} proxy-task steps' if c.pretrain_steps else ''}) "
          "in one jitted program ...", flush=True)
    t0 = time.perf_counter()
    train = jax.jit(ks.make_train(c, spec)).lower(k_train).compile()  # same key: same inits and houses
    compile_s = time.perf_counter() - t0
    params, houses, run_curves = jax.block_until_ready(train(k_train))
    train_s = time.perf_counter() - t0 - compile_s
    print(f"[{name}] trained in {train_s:.1f} s after {compile_s:.1f} s compiling "
          f"({c.agents * c.episodes / train_s:,.0f} episodes/s)", flush=True)
    checkpoint.save(out / "checkpoints" / f"{name}.npz", {"params": params, "houses": houses},
                    {"task": "keys", "policy": name, "seed": args.seed, "config": dataclasses.asdict(c)})
    trained[name] = params, houses
    curves[name] = jax.tree_util.tree_map(np.asarray, run_curves)
    timing[name] = {"train_wall_s": round(train_s, 2), "compile_s": round(compile_s, 2),
                    "episodes_per_s": round(c.agents * c.episodes / train_s),
                    "episodes_to_0.8": ks.episodes_to_reach(curves[name], c, 0.8),
                    "episodes_to_0.9": ks.episodes_to_reach(curves[name], c, 0.9)}
  print("evaluating ...", flush=True)
  summary = keys_report(cfg, spec, trained, k_eval, out)
  summary["run"] = {"agents": cfg.agents, "episodes_per_agent": cfg.episodes, **timing}
  np.savez_compressed(out / "curves.npz", **{f"{name}.{k}": v for name, c in curves.items() for k, v in c.items()})
  keys_curves(curves["gcn"], cfg, out / "curves.png")
  if len(variants) > 1:
    pretraining_curves(curves, cfg, out / "pretraining.png")
  for name, t in timing.items():
    print(f"[{name}] episodes to 0.8 success: {t['episodes_to_0.8']}, to 0.9: {t['episodes_to_0.9']}")
  return summary


def main(argv=None) -> int:
  args = parse(argv)
  from jaxnav.spec import SpecError, load_spec
  try:
    spec = load_spec(args.spec)
    spec.ruleset(args.ruleset)
    cfg = keys_config(args, spec) if args.task == "keys" else None
    out = run_dir(args)
  except (SpecError, OSError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  (out / "config.json").write_text(json.dumps(vars(args), indent=2) + "\n")
  print(f"jaxnav.train: {args.task} with the {args.agent} agent -> {out}")
  if args.task == "keys":
    summary = keys_study(args, cfg, spec, out)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plots = "curves.png, classwise.png" + (", pretraining.png" if args.pretrain_steps else "")
    print(f"outputs in {out}/: summary.json, table.md, {plots}, curves.npz, checkpoints/, config.json")
    return 0
  summary = random_baseline(args, spec, out)
  (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
  print(f"success {summary['success_mean']:.3f} ± {summary['success_std']:.3f} over {summary['episodes']} episodes,"
        f" {summary['steps_mean']:.1f} steps on average")
  print(f"outputs: {out}/summary.json, {out}/config.json" + (f", {out}/house_*.png" if args.maps else ""))
  return 0


if __name__ == "__main__":
  sys.exit(main())
