"""Training CLI: `python -m jaxnav.train`. With no flags: a small version of seed 000's keys study (a few minutes).

--task keys: GCN agents trained with REINFORCE on the graph-level search, 8 agents by default; seed 000's
full study is `--models 20 --inits 10`. --task objnav: the random-agent ObjectNav baseline in the MJX env.
Every run writes DIR/config.json and DIR/summary.json (plus plots and tables) and says where they went.
"""
import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace

from jaxnav.cli import ArgumentParser, add_compile_cache_flags, enable_compile_cache
from jaxnav.keys_maml import MamlConfig
from jaxnav.keys_study import KeysConfig

AGENTS = {"keys": ("gcn",), "objnav": ("random",)}
TASKS = tuple(AGENTS)


def parser() -> ArgumentParser:
  """Every flag of `python -m jaxnav.train`, with its default and help text (`--help`)."""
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
  keys.add_argument("--entropy", type=float, default=None,
                    help=f"weight of the entropy bonus (None: {d.entropy}; with --meta maml: {MamlConfig.entropy})")
  keys.add_argument("--houses", type=int, default=d.houses, help="training houses per agent")
  keys.add_argument("--held-out-targets", default=",".join(d.held_out_targets),
                    help="comma-separated target classes kept for the unseen_targets split")
  keys.add_argument("--eval-episodes", type=int, default=d.eval_episodes,
                    help="evaluation episodes per agent, split and policy (0: train only, for jaxnav.eval later)")
  keys.add_argument("--embodied-episodes", type=int, default=d.embodied_episodes,
                    help=f"unseen houses per agent (first {d.embodied_agents} agents) in which the MJX robot drives "
                         "the picks (0: skip)")
  keys.add_argument("--model-seed", type=int, default=d.model_seed,
                    help="placement model k is random_ruleset(spec, seed + k)")
  keys.add_argument("--model-support", default=None,
                    help="rule set whose target-landmark pairs the placement models keep ('' = random pairs; "
                         f"None: {d.model_support!r}; with --meta maml: {MamlConfig.model_support!r})")
  keys.add_argument("--pretrain-steps", type=int, default=100,
                    help="proxy-task pre-training steps for the gcn_pretrained agents (0: train without only)")
  m = MamlConfig()
  meta = p.add_argument_group("--meta maml: seed 004's MAML on the keys task (shares --held-out-targets, "
                              "--model-seed, --model-support, --houses, --entropy)")
  meta.add_argument("--meta", default="none", help="meta-learning: none, or maml (with --task keys)")
  meta.add_argument("--seeds", type=int, default=3, help="independent repetitions of the whole study (one vmap)")
  meta.add_argument("--train-models", type=int, default=m.train_models, help="placement models of meta-training")
  meta.add_argument("--unseen-models", type=int, default=m.unseen_models,
                    help="new placement models of the unseen_model and both_unseen scenarios")
  meta.add_argument("--unseen-model-seed", type=int, default=m.unseen_model_seed,
                    help="unseen model k is random_ruleset(spec, seed + k)")
  meta.add_argument("--iterations", type=int, default=m.iterations, help="N: outer (meta) updates")
  meta.add_argument("--meta-batch", type=int, default=m.meta_batch, help="tasks per outer update")
  meta.add_argument("--trajectories", type=int, default=m.trajectories,
                    help="K: episodes per inner step, per outer loss and per adaptation update")
  meta.add_argument("--inner-steps", type=int, default=m.inner_steps, help="inner SGD steps per task")
  meta.add_argument("--inner-lr", type=float, default=m.inner_lr, help="alpha: inner and adaptation SGD step")
  meta.add_argument("--outer-lr", type=float, default=m.outer_lr, help="beta: outer Adam learning rate")
  meta.add_argument("--learn-inner-lr", action="store_true", help="meta-learn alpha per parameter array")
  meta.add_argument("--first-order", action="store_true", help="first-order MAML (no second derivatives)")
  meta.add_argument("--adapt-updates", type=int, default=m.adapt_updates, help="Algorithm 2 updates per test task")
  meta.add_argument("--eval-tasks", type=int, default=m.eval_tasks, help="test tasks per scenario")
  meta.add_argument("--task-episodes", type=int, default=m.eval_episodes,
                    help="evaluation episodes per test task after adaptation")
  meta.add_argument("--target-encoding", default=m.target_encoding, choices=("word", "onehot"),
                    help="targets as word vectors or one-hot codes")
  meta.add_argument("--onehot-ablation", action="store_true",
                    help="also run the study with one-hot targets (seed 004's Our(oh) ablation)")
  objnav = p.add_argument_group("objnav task")
  objnav.add_argument("--envs", type=int, default=256, help="environments stepped together in one jitted batch")
  objnav.add_argument("--episodes", type=int, default=512, help="episodes to finish before stopping")
  objnav.add_argument("--chunk", type=int, default=25, help="env steps per jitted call (progress is reported between)")
  p.add_argument("--config", default=None, help="TOML recipe (train/*.toml); flags given here override it")
  p.add_argument("--seed", type=int, default=0, help="random seed")
  p.add_argument("--spec", default=None, help="scene spec TOML (None: the built-in one)")
  objnav.add_argument("--ruleset", default="keys", help="placement rule set of the spec")
  objnav.add_argument("--maps", type=int, default=3, help="top-down maps of the first houses to draw")
  p.add_argument("--out", default=None, help="run directory (None: runs/<task>-<agent>-<time>)")
  p.add_argument("--overwrite", action="store_true", help="allow writing into an existing non-empty run directory")
  add_compile_cache_flags(p)
  run = p.add_argument_group("run control (--task keys: chunks, checkpoints, resume, logs, devices)")
  run.add_argument("--log-every", type=int, default=25,
                   help="updates per jitted chunk; progress, metrics.jsonl and TensorBoard between chunks")
  run.add_argument("--checkpoint-every", type=int, default=100,
                   help="updates between resumable checkpoints (DIR/resume/*.npz; also at the end and on "
                        "SIGINT/SIGTERM)")
  run.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the interrupted run in DIR with its saved config (bitwise as if uninterrupted)")
  run.add_argument("--tensorboard", action="store_true", help="also write TensorBoard events to DIR/tensorboard")
  run.add_argument("--devices", type=int, default=1, help="shard the agents over this many devices")
  run.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="multi-host: jax.distributed coordinator address (with --num-processes, --process-id)")
  run.add_argument("--num-processes", type=int, default=1, help="multi-host: processes in the job")
  run.add_argument("--process-id", type=int, default=0, help="multi-host: this process's index")
  return p


def parse(argv):
  p = parser()
  saved = resumed_defaults(p, argv)
  args = p.parse_args(argv)
  if args.resume:
    changed = [k for k, v in saved.items() if getattr(args, k) != v]
    if args.config or changed:
      what = "--config" if args.config else f"--{changed[0].replace('_', '-')} {getattr(args, changed[0])}"
      p.exit(2, f"error: --resume {args.resume}: {what} differs from the run's config.json; a resumed run keeps "
                "its config\n")
    if args.task != "keys":
      p.exit(2, f"error: --resume {args.resume}: resuming is for --task keys runs (this is --task {args.task})\n")
    args.out, args.overwrite = args.resume, True
  if args.task not in TASKS:
    p.exit(2, f"error: --task {args.task!r} is unknown (choose from {', '.join(TASKS)})\n")
  if args.meta not in ("none", "maml") or (args.meta == "maml" and args.task != "keys"):
    p.exit(2, f"error: --meta {args.meta!r} is unknown for --task {args.task} (choose from none"
              f"{', maml' if args.task == 'keys' else ''})\n")
  args.agent = args.agent or AGENTS[args.task][0]
  if args.agent not in AGENTS[args.task]:
    p.exit(2, f"error: --agent {args.agent!r} is unknown for --task {args.task} "
              f"(choose from {', '.join(AGENTS[args.task])})\n")
  for name in ("envs", "episodes", "chunk", "models", "inits", "train_episodes", "episodes_per_update", "houses",
               "seeds", "train_models", "unseen_models", "iterations", "meta_batch", "trajectories", "inner_steps",
               "eval_tasks", "task_episodes", "log_every", "checkpoint_every", "devices", "num_processes"):
    if getattr(args, name) < 1:
      p.exit(2, f"error: --{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}\n")
  if not 0 <= args.process_id < args.num_processes:
    p.exit(2, f"error: --process-id {args.process_id} must be within [0, --num-processes {args.num_processes})\n")
  if args.num_processes > 1 and (not args.out or args.task != "keys" or args.meta != "none"):
    p.exit(2, "error: --num-processes > 1 runs --task keys studies and needs the same --out on every process\n")
  if args.devices > 1 and (args.task != "keys" or args.meta != "none"):
    p.exit(2, "error: --devices shards the agents of --task keys; this task runs on one device\n")
  if args.tensorboard:
    try:
      import tensorboardX  # noqa: F401
    except ImportError:
      p.exit(2, "error: --tensorboard needs tensorboardX (pip install 'jaxnav[tensorboard]')\n")
  for name in ("eval_episodes", "maps", "pretrain_steps", "model_seed", "embodied_episodes", "adapt_updates",
               "unseen_model_seed"):
    if getattr(args, name) < 0:
      p.exit(2, f"error: --{name.replace('_', '-')} must be at least 0, got {getattr(args, name)}\n")
  return args


RUN_CONTROL = ("resume", "out", "overwrite", "config", "compile_cache", "no_compile_cache", "tensorboard", "devices",
               "coordinator", "num_processes", "process_id")  # flags a resumed run may change


def resumed_defaults(p: ArgumentParser, argv) -> dict:
  """With --resume DIR: DIR/config.json's settings (not the run-control ones) as the parser's defaults."""
  pre = argparse.ArgumentParser(add_help=False)
  pre.add_argument("--resume")
  known, _ = pre.parse_known_args(argv)
  if not known.resume:
    return {}
  path = Path(known.resume) / "config.json"
  try:
    saved = json.loads(path.read_text())
  except FileNotFoundError:
    p.error(f"--resume {known.resume}: no config.json there (not a jaxnav.train run directory)")
  except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
    p.error(f"--resume {known.resume}: unreadable config.json ({e})")
  dests = {a.dest for a in p._actions}
  saved = {k: v for k, v in saved.items() if k in dests and k not in RUN_CONTROL} if isinstance(saved, dict) else {}
  p.set_defaults(**saved)
  return saved


def run_dir(args, primary: bool = True) -> Path:
  """The run directory, checked writable and (without --overwrite) empty; other processes of a multi-host job
  only read it (process 0 writes)."""
  out = Path(args.out) if args.out else Path("runs") / f"{args.task}-{args.agent}-{time.strftime('%Y%m%d-%H%M%S')}"
  if not primary:
    return out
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


def _or(value, default):
  """A flag that defaults per study (None: not given)."""
  return default if value is None else value


def keys_config(args, spec):
  """The KeysConfig of the flags, validated against the spec (SpecError naming the flag otherwise)."""
  from jaxnav.keys_study import held_out
  from jaxnav.spec import SpecError
  cfg = KeysConfig(models=args.models, inits=args.inits, episodes=args.train_episodes,
                   episodes_per_update=args.episodes_per_update, lr=args.lr, gamma=args.gamma,
                   baseline_decay=args.baseline_decay, entropy=_or(args.entropy, KeysConfig.entropy),
                   houses=args.houses,
                   held_out_targets=tuple(t.strip() for t in args.held_out_targets.split(",") if t.strip()),
                   eval_episodes=args.eval_episodes, embodied_episodes=args.embodied_episodes,
                   model_seed=args.model_seed, model_support=_or(args.model_support, KeysConfig.model_support))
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


def keys_variants(args, cfg) -> list:
  """[(name, KeysConfig)]: plain REINFORCE, then (with --pretrain-steps) the proxy-task pre-trained agents."""
  return [("gcn", cfg)] + ([("gcn_pretrained", dataclasses.replace(cfg, pretrain_steps=args.pretrain_steps))]
                           if args.pretrain_steps else [])


def resume_meta(args, name: str, c) -> dict:
  """What a resumable checkpoint of variant `name` must carry to continue this run (JSON round-tripped)."""
  return json.loads(json.dumps({"task": "keys", "policy": name, "seed": args.seed, "log_every": args.log_every,
                                "config": dataclasses.asdict(c)}))


def check_resume(args, cfg, out: Path) -> None:
  """Refuses (CheckpointError) resumable checkpoints in `out` that another config or seed wrote."""
  from jaxnav import checkpoint
  names = ([(f"maml_{e}", cfg) for e in maml_encodings(args, cfg)] if args.meta == "maml"
           else keys_variants(args, cfg))
  for name, c in names:
    path = out / "resume" / f"{name}.npz"
    if not path.exists():
      continue
    meta, want = checkpoint.read_meta(path), resume_meta(args, name, c)
    have = {k: meta.get(k) for k in want}
    if have != want:
      diff = sorted(k for k in want["config"] if (have.get("config") or {}).get(k) != want["config"][k])
      diff += [k for k in want if k != "config" and have[k] != want[k]]
      raise checkpoint.CheckpointError(f"{path}: written by a different run (differs in {', '.join(diff)}); "
                                       "it cannot continue this one")


def resumable(args, name: str, c, init, run, key, curve_names, batch: int, total: int, out: Path, log, stop,
              sharding=None, what: str = "", programs=None):
  """Trains `name` in jitted chunks — from DIR/resume/<name>.npz when there is one, else from `init(key)` — to
  `total` updates: (state, curves {name: (batch, total)}, timing). `run(state, n)` is one chunk (jaxnav.fit);
  `programs` (a dict) keeps the compiled init and chunks for another call with the same shapes."""
  import jax
  import numpy as np
  from jaxnav import checkpoint, devices
  from jaxnav.fit import fit

  like = jax.eval_shape(init, key)
  programs = {} if programs is None else programs
  path = out / "resume" / f"{name}.npz"
  timing = {"compile_s": 0.0, "train_wall_s": 0.0}
  t0 = time.perf_counter()
  if path.exists():
    blank = {k: jax.ShapeDtypeStruct((batch, total), np.float32) for k in curve_names}
    tree, meta = checkpoint.load(path, {"state": like, "curves": blank})
    state = jax.device_put(tree["state"], sharding) if sharding is not None else jax.device_put(tree["state"])
    curves = {k: np.array(v) for k, v in tree["curves"].items()}
    timing = meta["timing"]
    print(f"[{name}] resuming at update {int(state.update)} of {total} from {path}", flush=True)
  else:
    print(f"[{name}] {what}, {args.log_every} updates per jitted chunk"
          f"{f' on {args.devices} devices' if sharding is not None else ''} ...", flush=True)
    if "init" not in programs:
      programs["init"] = jax.jit(init, **({} if sharding is None else {"out_shardings": sharding})).lower(
          key).compile()
    timing["compile_s"] += time.perf_counter() - t0
    t1 = time.perf_counter()
    state = jax.block_until_ready(programs["init"](key))
    timing["train_wall_s"] += time.perf_counter() - t1
    curves = {k: np.full((batch, total), np.nan, np.float32) for k in curve_names}

  def save(state, curves, chunks):
    state = devices.to_host(state)  # every process takes part in the gather; process 0 writes
    if not devices.is_primary():
      return
    path.parent.mkdir(exist_ok=True)
    so_far = {"compile_s": timing["compile_s"] + chunks["compile_s"],
              "train_wall_s": timing["train_wall_s"] + chunks["train_s"]}
    checkpoint.save(path, {"state": state, "curves": curves},
                    {**resume_meta(args, name, c), "update": int(state.update), "timing": so_far})

  state, chunks = fit(run, state, curves, total=total, chunk=args.log_every, checkpoint_every=args.checkpoint_every,
                      save=save, sharding=sharding, stop=stop, log=lambda u, m, rate: log.log(name, u, total, m, rate),
                      programs=programs.setdefault("chunks", {}))
  timing["compile_s"] += chunks["compile_s"]
  timing["train_wall_s"] += chunks["train_s"]
  return state, curves, timing


def keys_train_variant(args, name, c, spec, key, out: Path, log, stop):
  """Trains one variant of the keys study, resumably: (params, houses, curves, timing)."""
  import jax
  from jaxnav import devices
  from jaxnav import keys_study as ks

  trainer = ks.make_trainer(c, spec)
  sharding = devices.agent_sharding(args.devices, jax.eval_shape(trainer.init, key)) if args.devices > 1 else None
  what = (f"{c.agents} agents x {c.episodes} episodes ({c.updates} updates of {c.episodes_per_update}"
          f"{f', after {c.pretrain_steps} proxy-task steps' if c.pretrain_steps else ''})")
  state, curves, timing = resumable(args, name, c, trainer.init, trainer.run, key,
                                    ("success", "steps", "reward", "loss"), c.agents, c.updates, out, log, stop,
                                    sharding, what)  # the same key for every variant: same inits and houses
  params, houses = devices.to_host((state.params, state.houses)) if jax.process_count() > 1 else (state.params,
                                                                                                   state.houses)
  return params, houses, curves, {k: round(v, 2) for k, v in timing.items()}


def keys_worker(args, cfg, spec, out: Path) -> int:
  """A multi-host job's process > 0: trains its shard of every variant beside process 0, writes nothing."""
  import jax
  from jaxnav.fit import Stopped, stop_signals
  k_train, _ = jax.random.split(jax.random.key(args.seed))
  silent = SimpleNamespace(log=lambda *a: None)
  try:
    with stop_signals() as stop:
      for name, c in keys_variants(args, cfg):
        keys_train_variant(args, name, c, spec, k_train, out, silent, stop)
  except Stopped as e:
    return e.code
  print(f"process {jax.process_index()}: training done; process 0 writes {out}")
  return 0


def keys_study(args, cfg, spec, out: Path, log, stop) -> dict:
  """Trains every agent (without, then with pre-training) in jitted chunks, saves, evaluates, plots; `stop`:
  the signals caught so far (see jaxnav.fit)."""
  import jax
  import numpy as np
  from jaxnav import checkpoint
  from jaxnav import keys_study as ks
  from jaxnav.eval import keys_report
  from jaxnav.plots import keys_curves, pretraining_curves

  k_train, k_eval = jax.random.split(jax.random.key(args.seed))
  trained, curves, timing = {}, {}, {}
  (out / "checkpoints").mkdir(exist_ok=True)
  variants = keys_variants(args, cfg)
  for name, c in variants:
    params, houses, curves[name], t = keys_train_variant(args, name, c, spec, k_train, out, log, stop)
    print(f"[{name}] trained in {t['train_wall_s']:.1f} s after {t['compile_s']:.1f} s compiling "
          f"({c.agents * c.episodes / t['train_wall_s']:,.0f} episodes/s)", flush=True)
    checkpoint.save(out / "checkpoints" / f"{name}.npz", {"params": params, "houses": houses},
                    {"task": "keys", "policy": name, "seed": args.seed, "config": dataclasses.asdict(c)})
    trained[name] = params, houses
    timing[name] = {**t, "episodes_per_s": round(c.agents * c.episodes / t["train_wall_s"]),
                    "episodes_to_0.8": ks.episodes_to_reach(curves[name], c, 0.8),
                    "episodes_to_0.9": ks.episodes_to_reach(curves[name], c, 0.9)}
  if cfg.eval_episodes:
    print("evaluating ...", flush=True)
  summary = keys_report(cfg, spec, trained, k_eval, out) if cfg.eval_episodes else {}  # 0: jaxnav.eval later
  summary["run"] = {"agents": cfg.agents, "episodes_per_agent": cfg.episodes, **timing}
  np.savez_compressed(out / "curves.npz", **{f"{name}.{k}": v for name, c in curves.items() for k, v in c.items()})
  keys_curves(curves["gcn"], cfg, out / "curves.png")
  if len(variants) > 1:
    pretraining_curves(curves, cfg, out / "pretraining.png")
  for name, t in timing.items():
    print(f"[{name}] episodes to 0.8 success: {t['episodes_to_0.8']}, to 0.9: {t['episodes_to_0.9']}")
  return summary


def maml_config(args, spec) -> MamlConfig:
  """The MamlConfig of the flags, validated against the spec (SpecError naming the setting otherwise)."""
  from jaxnav.keys_maml import validate
  cfg = MamlConfig(train_models=args.train_models, unseen_models=args.unseen_models, houses=args.houses,
                   held_out_targets=tuple(t.strip() for t in args.held_out_targets.split(",") if t.strip()),
                   model_seed=args.model_seed, unseen_model_seed=args.unseen_model_seed,
                   model_support=_or(args.model_support, MamlConfig.model_support), iterations=args.iterations,
                   meta_batch=args.meta_batch,
                   trajectories=args.trajectories, inner_steps=args.inner_steps, inner_lr=args.inner_lr,
                   outer_lr=args.outer_lr, learn_inner_lr=args.learn_inner_lr, first_order=args.first_order,
                   entropy=_or(args.entropy, MamlConfig.entropy), adapt_updates=args.adapt_updates,
                   eval_tasks=args.eval_tasks,
                   eval_episodes=args.task_episodes, target_encoding=args.target_encoding)
  validate(cfg, spec)
  return cfg


def maml_encodings(args, cfg: MamlConfig) -> list:
  """The study's target encoding, then (with --onehot-ablation) the other one."""
  return [cfg.target_encoding] + (["onehot" if cfg.target_encoding == "word" else "word"]
                                  if args.onehot_ablation else [])


def maml_study(args, cfg: MamlConfig, spec, out: Path, log, stop) -> dict:
  """Seed 004 on the keys task for `--seeds` seeds vmapped, in resumable chunks of meta-updates, then evaluated
  (and once more with the other target encoding for the ablation: the same compiled programs, the encoding is an
  array); writes the table, adaptation and meta-training plots, curves and meta-parameters."""
  import jax
  import numpy as np
  from jaxnav import checkpoint
  from jaxnav import keys_maml as km
  from jaxnav.plots import maml_adaptation, maml_training

  study = km.make_study(cfg, spec)
  axes = km.StudyState(0, 0, 0, 0, 0, 0, None)  # the update counter is shared by the seeds
  begin = jax.vmap(study.begin, (0, None), axes)
  advance = lambda st, n: jax.vmap(lambda s: study.advance(s, n), (axes,), (axes, 0))(st)  # noqa: E731
  finish = jax.jit(jax.vmap(study.finish, (axes,)))
  seed_keys = jax.random.split(jax.random.key(args.seed), args.seeds)
  results, timing, programs = {}, {}, {}  # one set of compiled programs for both encodings (an array in the state)
  for encoding in maml_encodings(args, cfg):
    vectors = km.target_vectors(spec, dataclasses.replace(cfg, target_encoding=encoding))
    what = (f"{args.seeds} seeds x {cfg.iterations} meta-updates of {cfg.meta_batch} tasks, the plain agent on "
            f"the same {cfg.iterations * cfg.episodes_per_update} episodes; {encoding} targets")
    state, curves, t = resumable(args, f"maml_{encoding}", cfg, lambda kv: begin(*kv), advance, (seed_keys, vectors),
                                 ("inner_success", "outer_success", "plain_success"), args.seeds, cfg.iterations,
                                 out, log, stop, what=what, programs=programs)
    print(f"[maml_{encoding}] evaluating {len(km.SCENARIOS)} scenarios x {cfg.eval_tasks} tasks x "
          f"{len(km.METHODS)} methods ...", flush=True)
    t0 = time.perf_counter()
    if "finish" not in programs:
      programs["finish"] = finish.lower(state).compile()
    t1 = time.perf_counter()
    result = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(programs["finish"](state)))
    t["compile_s"] += t1 - t0
    t["wall_s"] = t.pop("train_wall_s") + time.perf_counter() - t1
    results[encoding] = {**result, "baseline_curve": curves["plain_success"],
                         "meta_curve": {k: curves[k] for k in ("inner_success", "outer_success")}}
    timing[f"{encoding}_targets"] = {k: round(v, 2) for k, v in t.items()}
    print(f"[maml_{encoding}] done: {t['wall_s']:.1f} s after {t['compile_s']:.1f} s compiling", flush=True)
  main = results[cfg.target_encoding]
  summary = km.summarise(main, cfg)
  summary["run"] = {"seeds": args.seeds, "meta_training_episodes": cfg.iterations * cfg.episodes_per_update,
                    **timing}
  text = km.table(summary, cfg)
  if args.onehot_ablation:
    summary["ablation_target_encoding"] = {enc: km.summarise(r, cfg) for enc, r in results.items()}
    text += "\n" + km.ablation_table(summary["ablation_target_encoding"])
  (out / "table.md").write_text(text)
  print(text)
  maml_adaptation(main, km.SCENARIOS, km.METHODS, out / "adaptation.png")
  maml_training(main, out / "meta_training.png")
  np.savez_compressed(out / "curves.npz", **{
      f"{enc}.{scenario}.{method}": r[scenario][method]["curve"] for enc, r in results.items()
      for scenario in km.SCENARIOS for method in km.METHODS},
      **{f"{enc}.meta.{k}": v for enc, r in results.items() for k, v in r["meta_curve"].items()},
      **{f"{enc}.no_adapt_training": r["baseline_curve"] for enc, r in results.items()})
  (out / "checkpoints").mkdir(exist_ok=True)
  checkpoint.save(out / "checkpoints" / "maml.npz", main["params"],
                  {"task": "keys", "meta": "maml", "seed": args.seed, "seeds": args.seeds,
                   "config": dataclasses.asdict(cfg)})
  return summary


def main(argv=None) -> int:
  args = parse(argv)
  enable_compile_cache(args)
  from jaxnav import devices
  from jaxnav.checkpoint import CheckpointError
  from jaxnav.spec import SpecError, load_spec
  try:
    if args.num_processes > 1:
      devices.initialize_distributed(args.coordinator, args.num_processes, args.process_id)
    spec = load_spec(args.spec)
    spec.ruleset(args.ruleset)
    if args.meta == "maml":
      cfg = maml_config(args, spec)
    else:
      cfg = keys_config(args, spec) if args.task == "keys" else None
    if args.task == "keys" and args.meta == "none":
      devices.check(args.devices, cfg.agents)
    out = run_dir(args, devices.is_primary())
    if args.resume:
      check_resume(args, cfg, out)
  except (SpecError, CheckpointError, OSError, ValueError, RuntimeError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  if not devices.is_primary():
    return keys_worker(args, cfg, spec, out)
  if not args.resume:  # a resumed run keeps the config.json it was started with
    resolved = {"resolved": dataclasses.asdict(cfg)} if cfg is not None else {}  # per-study defaults filled in
    (out / "config.json").write_text(json.dumps({**vars(args), **resolved}, indent=2) + "\n")
  print(f"jaxnav.train: {args.task} with the {args.agent} agent{' (MAML)' if args.meta == 'maml' else ''} -> {out}",
        flush=True)
  if args.task == "keys":
    from jaxnav.fit import NONFINITE_EXIT, Stopped, stop_signals
    from jaxnav.progress import RunLog
    log = RunLog(out, args.tensorboard)
    try:
      with stop_signals() as stop:
        summary = (maml_study if args.meta == "maml" else keys_study)(args, cfg, spec, out, log, stop)
    except Stopped as e:
      hint = "" if e.code == NONFINITE_EXIT else f"; continue with: python -m jaxnav.train --resume {out}"
      print(f"stopped: {e} ({out}/resume/){hint}", file=sys.stderr)
      return e.code
    finally:
      log.close()
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if args.meta == "maml":
      files = "table.md, adaptation.png, meta_training.png, curves.npz, checkpoints/maml.npz"
    else:
      files = ("table.md, classwise.png, " if cfg.eval_episodes else "") + "curves.png" + (
          ", pretraining.png" if args.pretrain_steps else "") + ", curves.npz, checkpoints/"
    print(f"outputs in {out}/: summary.json, {files}, metrics.jsonl, resume/, config.json"
          f"{', tensorboard/' if args.tensorboard else ''}")
    return 0
  summary = random_baseline(args, spec, out)
  (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
  print(f"success {summary['success_mean']:.3f} ± {summary['success_std']:.3f} over {summary['episodes']} episodes,"
        f" {summary['steps_mean']:.1f} steps on average")
  print(f"outputs: {out}/summary.json, {out}/config.json" + (f", {out}/house_*.png" if args.maps else ""))
  return 0


if __name__ == "__main__":
  sys.exit(main())
