"""The research workflow every task shares: run-control settings, the study the CLIs dispatch on, the run
directory, and the resume driver (train in checkpointed chunks from where an interrupted run stopped)."""

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Callable, NamedTuple

import jax
import numpy as np

from jaxnav import checkpoint, devices
from jaxnav.config import flat_fields, from_dict, option, regroup
from jaxnav.fit import fit
from jaxnav.progress import RunLog
from jaxnav.spec import SceneSpec, load_spec


@dataclasses.dataclass(frozen=True)
class RunConfig:
  """How a run is driven (not what it computes): a resumed run may change these."""

  seed: int = option(0, "random seed")
  spec: str = option(None, "scene spec: a TOML file or a built-in name (default, large; None: default)")
  out: str = option(None, "run directory (None: runs/<task>-<agent>-<time>)")
  overwrite: bool = option(False, "allow writing into an existing non-empty run directory")
  log_every: int = option(25, "updates per jitted chunk; progress, metrics.jsonl and TensorBoard between chunks", min=1)
  checkpoint_every: int = option(
    100, "updates between resumable checkpoints (DIR/resume/*.npz; also at the end and on SIGINT/SIGTERM)", min=1
  )
  resume: str = option(
    None, "continue the interrupted run in this directory with its saved config (bitwise as if uninterrupted)"
  )
  tensorboard: bool = option(False, "also write TensorBoard events to DIR/tensorboard")
  devices: int = option(
    0,
    "shard the study's batch over this many devices (0: as many of the devices there are as divide the batch; on a "
    "CPU one host device per core)",
    min=0,
  )
  coordinator: str = option(
    None,
    "multi-host: jax.distributed coordinator address HOST:PORT (None: $JAX_COORDINATOR_ADDRESS or the cluster's, "
    "e.g. SLURM's)",
  )
  num_processes: int = option(1, "multi-host: processes in the job", min=1)
  process_id: int = option(
    -1, "multi-host: this process's index (-1: the cluster's, e.g. $SLURM_PROCID; a single process: 0)", min=-1
  )


# settings a resumed run may change; it keeps the rest (seed, spec and chunking decide what it computes)
RUN_CONTROL = tuple(
  f.name for f in dataclasses.fields(RunConfig) if f.name not in ("seed", "spec", "log_every", "checkpoint_every")
) + ("config", "compile_cache", "no_compile_cache")


def resumed_defaults(resumed: dict, flags: set, owns_agent: bool) -> dict:
  """A run's saved settings (its config.json's) that become a resumed run's flag defaults: all but run control,
  with what older versions wrote read as they meant it."""
  saved = {k: v for k, v in resumed.items() if k in flags and k not in RUN_CONTROL}
  if owns_agent and saved.get("agent") == "actor_critic":
    saved["agent"] = "a2c"  # objnav runs made before the graph agents named their one network "actor_critic"
  if "shuffle_blocks" in flags and "shuffle_blocks" not in resumed:
    saved["shuffle_blocks"] = resumed.get("devices", 1)  # before the flag, PPO shuffled within each device's envs
  if "start_from" in flags and "start_from" not in resumed:
    saved["start_from"] = ""  # meta-learners made before the flag started fresh or from --start-steps
  if "start_anneal" in flags and "start_anneal" not in resumed:
    saved["start_anneal"] = False  # before the flag, a meta-learner's PPO start kept its learning rate
  return saved


class Study:
  """A task's study as jaxnav.train and jaxnav.eval run it (one registry entry): a subclass names its config and
  defines `train`; checking, resuming, sharding and re-scoring are optional. A config with an `agent` field has its
  own --agent (the agents to train); otherwise `agents` are the CLI's --agent choices, the first the default."""

  config: type  # frozen dataclass: its fields are the task's flags and recipe keys
  agents: tuple = ("plain",)
  resumable: bool = False  # trains in checkpointed chunks: --resume, --log-every, NaN guard
  evaluation: tuple = ()  # config fields only the scoring after training reads: a resumed run may change them
  scored: bool = False  # load and score re-score its runs (jaxnav.eval)
  cpu_devices: int = 0  # the host devices a CPU run shards over unless --devices says (0: one per core)

  def owns_agent(self) -> bool:
    """Whether the config has its own --agent (a list of agents to train) instead of the one-agent flag."""
    return any(f.name == "agent" for f, _ in flat_fields(self.config))

  def agent_name(self, name: str) -> str:
    """The one-agent flag's value as this study names it now (an older name mapped to its new one)."""
    return name

  def validate(self, cfg, spec: SceneSpec) -> None:
    """SpecError (one line) naming the first impossible setting; the fields' minimums are checked before."""

  def train(self, cfg, job: "Job") -> tuple[dict | None, list]:
    """Trains and scores: (summary, [output files]) for DIR; (None, []) on a worker process of a multi-host job."""
    raise NotImplementedError

  def checkpoints(self, cfg) -> list:
    """[(name, cfg)]: the resumable checkpoints a run of `cfg` writes, for --resume's checks."""
    return []

  def shards(self, cfg) -> tuple[int, str] | None:
    """(count, noun) of the batch --devices and the multi-host flags shard; None: it runs on one device."""
    return None

  def load(self, path: Path, spec: SceneSpec):
    """(config, trained, seed) of a run directory or one checkpoint; CheckpointError if foreign."""
    raise NotImplementedError

  def score(self, loaded, spec: SceneSpec, episodes: int | None, seed: int | None, out: Path) -> tuple[dict, list]:
    """jaxnav.eval's step: the loaded run scored with `episodes` per split under `seed` (None: the run's)."""
    raise NotImplementedError


class Policy(NamedTuple):
  """One trained agent (one seed of its run) acting on one env's observations (gymnasium's dict): jaxnav.load_policy."""

  act: Callable  # (obs, carry) -> (action () int32, carry), jitted
  initial_carry: Callable  # (key | None) -> the carry at an episode's start (the key draws sampled actions)
  agent: str  # the run's name for it, e.g. "ppo"
  seed: int  # which of the run's training seeds
  task: str


class Job(NamedTuple):
  """What a task's run gets besides its own config."""

  task: str
  run: RunConfig
  spec: SceneSpec
  out: Path
  log: RunLog | None
  stop: list  # the signals caught so far (jaxnav.fit.stop_signals)


def run_dir(
  out: str | None, default_name: str, overwrite: bool, primary: bool = True, resume: str | None = None
) -> Path:
  """The run directory, checked writable and (without `overwrite`) empty; a training run that does not `resume`
  it ('') drops the resumable checkpoints and the metrics log an earlier run left there (DIR/resume/,
  DIR/metrics.jsonl), so that nothing continues from them (None, not a training run: they stay); other processes
  of a multi-host job only read it (process 0 writes)."""
  out = Path(out) if out else Path("runs") / f"{default_name}-{time.strftime('%Y%m%d-%H%M%S')}"
  if not primary:
    return out
  if out.exists() and any(out.iterdir()) and not overwrite:
    raise OSError(f"run directory {out} exists and is not empty (pass --overwrite to reuse it)")
  if resume == "" and (out / "resume").is_dir():
    shutil.rmtree(out / "resume")
    print(f"[note] {out}/resume/ removed: an earlier run's checkpoints (--resume {out} continues one)", flush=True)
  if resume == "" and (out / "metrics.jsonl").is_file():
    (out / "metrics.jsonl").unlink()  # the log is appended to (a resumed run goes on after its checkpoint)
  out.mkdir(parents=True, exist_ok=True)
  probe = out / ".write-test"
  probe.write_text("")
  probe.unlink()
  return out


def resume_meta(job_task: str, run: RunConfig, name: str, cfg) -> dict:
  """What a resumable checkpoint of `name` must carry to continue this run (JSON round-tripped)."""
  return json.loads(
    json.dumps(
      {
        "task": job_task,
        "policy": name,
        "seed": run.seed,
        "log_every": run.log_every,
        "config": dataclasses.asdict(cfg),
      }
    )
  )


def write_config(out: Path, flags: dict, cfg, saved: dict | None, evaluation: tuple) -> None:
  """DIR/config.json: a new run's flags and resolved config; a resumed run (`saved`, its config.json) keeps its
  own, but for the evaluation settings it was resumed with (the task's `evaluation` fields)."""
  resolved = json.loads(json.dumps(dataclasses.asdict(cfg)))
  if saved is None or saved.get("resolved") != resolved:
    base = flags if saved is None else {**saved, **{k: flags[k] for k in evaluation}}
    (out / "config.json").write_text(json.dumps({**base, "resolved": resolved}, indent=2) + "\n")


def check_resume(task_name: str, task: Study, cfg, run: RunConfig, out: Path) -> None:
  """Refuses (CheckpointError) resumable checkpoints in `out` that another config or seed wrote."""
  for name, c in task.checkpoints(cfg):
    path = out / "resume" / f"{name}.npz"
    if not path.exists():
      continue
    meta, want = checkpoint.read_meta(path), resume_meta(task_name, run, name, c)
    have = {k: meta.get(k) for k in want}
    if isinstance(have["config"], dict):  # written before some fields were grouped: compare as grouped now
      have["config"] = recorded(regroup(type(c), c, have["config"]), want["config"])
    for config in (have["config"], want["config"]):  # the training is the same whatever its scoring
      for k in task.evaluation if isinstance(config, dict) else ():
        config.pop(k, None)
    if have != want:
      diff = sorted(_differences(have.get("config") or {}, want["config"]))
      diff += [k for k in want if k != "config" and have[k] != want[k]]
      raise checkpoint.CheckpointError(
        f"{path}: written by a different run (differs in {', '.join(diff)}); it cannot continue this one"
      )


def recorded(have: dict, want: dict) -> dict:
  """An asdict'ed saved config with the fields it has no record of (added after it was written) taken from
  `want`: what they meant then is resumed_defaults' to say (shuffle_blocks: the saved --devices)."""
  out = dict(have)
  for k, v in want.items():
    if k not in out:
      out[k] = v
    elif isinstance(v, dict) and isinstance(out[k], dict):
      out[k] = recorded(out[k], v)
  return out


def _differences(have: dict, want: dict) -> list:
  """The (flat) field names whose values differ between two asdict'ed configs."""
  out = []
  for k, v in want.items():
    if isinstance(v, dict):
      out += _differences(have.get(k) if isinstance(have.get(k), dict) else {}, v)
    elif have.get(k) != v:
      out.append(k)
  return out


def resumable(
  job: Job,
  name: str,
  cfg,
  init,
  run,
  key,
  curve_names,
  batch: int,
  total: int,
  sharding=None,
  what: str = "",
  programs=None,
  args=(),
):
  """Trains `name` in jitted chunks — from DIR/resume/<name>.npz when there is one, else from `init(key, *args)` —
  to `total` updates: (state, curves {name: (batch, total)}, timing). `run(state, n, *args)` is one chunk
  (jaxnav.fit); `programs` (a dict) keeps the compiled init and chunks for another call with the same shapes."""
  like = jax.eval_shape(init, key, *args)
  programs = {} if programs is None else programs
  path = job.out / "resume" / f"{name}.npz"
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
    if job.log is not None:
      print(
        f"[{name}] {what}, {job.run.log_every} updates per jitted chunk"
        f"{f' on {job.run.devices} devices' if sharding is not None else ''} ...",
        flush=True,
      )
    if "init" not in programs:
      programs["init"] = (
        jax.jit(init, **({} if sharding is None else {"out_shardings": sharding})).lower(key, *args).compile()
      )
    timing["compile_s"] += time.perf_counter() - t0
    t1 = time.perf_counter()
    state = jax.block_until_ready(programs["init"](key, *args))
    timing["train_wall_s"] += time.perf_counter() - t1
    curves = {k: np.full((batch, total), np.nan, np.float32) for k in curve_names}

  def save(state, curves, chunks):
    state = devices.to_host(state)  # every process takes part in the gather; process 0 writes
    if not devices.is_primary():
      return
    path.parent.mkdir(exist_ok=True)
    so_far = {
      "compile_s": timing["compile_s"] + chunks["compile_s"],
      "train_wall_s": timing["train_wall_s"] + chunks["train_s"],
    }
    checkpoint.save(
      path,
      {"state": state, "curves": curves},
      {**resume_meta(job.task, job.run, name, cfg), "update": int(state.update), "timing": so_far},
    )

  log = (lambda u, m, rate: job.log.log(name, u, total, m, rate)) if job.log is not None else (lambda *a: None)
  state, chunks = fit(
    run,
    state,
    curves,
    total=total,
    chunk=job.run.log_every,
    checkpoint_every=job.run.checkpoint_every,
    save=save,
    sharding=sharding,
    stop=job.stop,
    log=log,
    programs=programs.setdefault("chunks", {}),
    args=args,
  )
  timing["compile_s"] += chunks["compile_s"]
  timing["train_wall_s"] += chunks["train_s"]
  return state, curves, timing


def report_rate(name: str, timing: dict, rate: float, unit: str, digits: int = 0) -> None:
  """Prints how long run `name` trained (timing {"train_wall_s", "compile_s"}) and at what rate of `unit`/s."""
  print(
    f"[{name}] trained in {timing['train_wall_s']:.1f} s after {timing['compile_s']:.1f} s compiling "
    f"({rate:,.{digits}f} {unit}/s)",
    flush=True,
  )


def save_trained(job: Job, name: str, tree, cfg, timing: dict, count: float, unit: str, digits: int = 0, **meta):
  """Reports run `name`'s training time and its rate in `count` `unit` (report_rate), then saves `tree` as
  checkpoints/NAME.npz with {"task", "policy": name, **meta, "seed", "config"}; returns the rate."""
  rate = count / max(timing["train_wall_s"], 1e-9)
  report_rate(name, timing, rate, unit, digits)
  (job.out / "checkpoints").mkdir(exist_ok=True)
  checkpoint.save(
    job.out / "checkpoints" / f"{name}.npz",
    tree,
    {"task": job.task, "policy": name, **meta, "seed": job.run.seed, "config": dataclasses.asdict(cfg)},
  )
  return rate


def checkpoint_files(path: Path, pattern: str = "*.npz") -> list[Path]:
  """A run directory's checkpoints/`pattern` sorted by name, or the one checkpoint file `path`."""
  files = sorted((path / "checkpoints").glob(pattern)) if path.is_dir() else [path]
  if not files:
    raise checkpoint.CheckpointError(f"{path}: no checkpoints/{pattern} in this run directory")
  return files


def read_run(path: Path, config: type, task: str, meta: str = "", pattern: str = "*.npz"):
  """(the run's config, [(checkpoint file, its metadata)]) of a run directory's checkpoints/`pattern` (or the one
  checkpoint `path`), sorted by name; CheckpointError naming the first file that is missing, of another task
  (`meta`: its --meta, "" for none), of a config this version cannot read, or of another config than the first."""
  files = checkpoint_files(path, pattern)
  want = task + (f" --meta {meta}" if meta else "")
  cfg, out = None, []
  for f in files:
    m = checkpoint.read_meta(f)
    if m.get("task") != task or (m.get("meta") or "") != meta:
      have = f"{m.get('task')!r}" + (f" --meta {m['meta']!r}" if m.get("meta") else "")
      raise checkpoint.CheckpointError(f"{f}: a checkpoint of task {have}, not {want}")
    try:
      c = from_dict(config, m["config"])
    except (KeyError, TypeError) as e:
      raise checkpoint.CheckpointError(f"{f}: its config does not fit this version of jaxnav ({e})") from None
    if cfg is not None and c != cfg:
      raise checkpoint.CheckpointError(f"{f}: trained with another config than {files[0]}")
    cfg = c
    out.append((f, m))
  return cfg, out


def rescore(loaded, episodes, seed, out: Path, score: Callable, count: str):
  """jaxnav.eval's step every task shares: the loaded run's (config, trained, seed) scored with `episodes` per
  split (default: the run's, else the config's default) under `seed` (default: the run's) by
  score(cfg, trained, key) -> (summary, files); summary["run"] says with what (`count`: "seeds" or "agents")."""
  cfg, trained, run_seed = loaded
  cfg = dataclasses.replace(cfg, eval_episodes=episodes or cfg.eval_episodes or type(cfg)().eval_episodes)
  seed = seed if seed is not None else (run_seed or 0)
  size = getattr(cfg, count)
  print(
    f"jaxnav.eval: {', '.join(trained)} ({size} {count}, {cfg.eval_episodes} episodes per split) -> {out}", flush=True
  )
  summary, files = score(cfg, trained, jax.random.split(jax.random.key(seed))[1])
  summary["run"] = {count: size, "eval_episodes": cfg.eval_episodes, "seed": seed, "config": dataclasses.asdict(cfg)}
  return summary, files


def run_spec(path: Path, spec):
  """`spec` (a SceneSpec, a file or a built-in name), else the one the run's config.json names, else the default."""
  if spec is None and (path / "config.json").is_file():
    spec = json.loads((path / "config.json").read_text()).get("spec")
  return spec if hasattr(spec, "grid") else load_spec(spec)
