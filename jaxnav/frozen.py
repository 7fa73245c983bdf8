"""Frozen episode sets on disk: tasks (EnvParams, the houses as arrays) stored leaf by leaf in one compressed file
per split, beside the spec they were built in and a manifest of content hashes; reading checks the hashes and needs
no house generator. The tasks' benchmarks (jaxnav/tasks/*/benchmark.py) say what goes in them."""

import contextlib
import dataclasses
import hashlib
import importlib.metadata
import json
import shutil
import subprocess
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.envs.objnav import EnvParams
from jaxnav.layout import Layout
from jaxnav.spec import SceneSpec, SpecError, load_spec, spec_file, with_horizon
from jaxnav.workflow import run_spec
from jaxnav.world import Geoms

FILES = Path(__file__).parent / "benchmarks"  # jaxnav/benchmarks/<name>/: installed with the package
ROUNDING = 1e-5  # metres or radians: a regenerated float leaf within this of the stored one is the same


def flat(tasks: EnvParams) -> dict:
  """{"layout.room_active": (E, ...), ..., "target": (E,)} host arrays of every leaf."""
  leaves = jax.tree_util.tree_flatten_with_path(tasks)[0]
  return {jax.tree_util.keystr(p, simple=True, separator="."): np.asarray(x) for p, x in leaves}


def unflat(arrays) -> EnvParams:
  """EnvParams from flat's arrays, by field name (no generator, no tracing); SpecError naming the leaves a stored
  file lacks (a field this version of jaxnav added)."""
  names = {
    f"{prefix}.{f.name}" for cls, prefix in ((Layout, "layout"), (Geoms, "geoms")) for f in dataclasses.fields(cls)
  }
  missing = sorted(names - set(arrays))
  if missing:
    raise SpecError(f"the stored tasks lack {', '.join(missing)}: frozen by another version of jaxnav's houses")
  part = lambda cls, prefix: cls(**{f.name: arrays[f"{prefix}.{f.name}"] for f in dataclasses.fields(cls)})  # noqa: E731
  return EnvParams(layout=part(Layout, "layout"), geoms=part(Geoms, "geoms"), target=arrays["target"])


def content_hash(arrays: dict) -> str:
  """sha256 over the arrays' names, dtypes, shapes and bytes (not the zip container, whose timestamps vary)."""
  h = hashlib.sha256()
  for name in sorted(arrays):
    a = np.ascontiguousarray(arrays[name])
    h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
    h.update(a.tobytes())
  return h.hexdigest()


def file_hash(path: Path) -> str:
  return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@contextlib.contextmanager
def building(name: str, spec: str, root: Path = FILES):
  """The folder a new benchmark version is written in (a hidden sibling, with the built-in spec `spec` copied in as
  spec.toml), renamed to root/<name>/ once the body is done and removed if it fails; SpecError if that version
  exists (a benchmark is never redrawn) or the spec has a base (the copy would not hold all of it)."""
  out, partial = Path(root) / name, Path(root) / f".{name}.partial"
  if out.exists():
    raise SpecError(f"{out} exists: a frozen benchmark is never redrawn (freeze a new version under a new name)")
  source = spec_file(spec)
  if "base" in tomllib.loads(source.read_text()):
    raise SpecError(f"{source} extends another spec (base): freeze from a spec file that holds all of itself")
  shutil.rmtree(partial, ignore_errors=True)
  partial.mkdir(parents=True)
  shutil.copyfile(source, partial / "spec.toml")
  try:
    yield partial
  except BaseException:
    shutil.rmtree(partial, ignore_errors=True)
    raise
  partial.rename(out)


def write_split(out: Path, split: str, arrays: dict) -> dict:
  """out/<split>.npz; its manifest entry {content_sha256, bytes}."""
  np.savez_compressed(out / f"{split}.npz", **arrays)
  return {"content_sha256": content_hash(arrays), "bytes": (out / f"{split}.npz").stat().st_size}


def write_manifest(out: Path, entries: dict) -> None:
  """out/manifest.json: `entries` (name, task, protocol, horizon: the env steps an episode may take, splits, ...)
  with the spec's hash and the code that drew the episodes."""
  drawn = {**code_version(), "jax": jax.__version__}
  manifest = {**entries, "spec_sha256": file_hash(out / "spec.toml"), "drawn_with": drawn}
  (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")


def manifest(name: str, root: Path = FILES) -> dict:
  """A frozen benchmark's manifest.json; SpecError naming the benchmarks there are if `name` is not one."""
  path = Path(root) / name / "manifest.json"
  if not path.is_file():
    there = sorted(p.parent.name for p in Path(root).glob("*/manifest.json"))
    raise SpecError(f"no benchmark {name!r} (there are: {', '.join(there) or 'none'})")
  return json.loads(path.read_text())


def read_split(name: str, split: str, root: Path = FILES) -> tuple[dict, SceneSpec, dict]:
  """(arrays, the frozen spec cut at the protocol's horizon, manifest) of a split, checked against the manifest's
  hashes; SpecError naming what differs."""
  m, here = manifest(name, root), Path(root) / name
  if split not in m["splits"]:
    raise SpecError(f"{name} has no split {split!r} (it has {', '.join(m['splits'])})")
  if file_hash(here / "spec.toml") != m["spec_sha256"]:
    raise SpecError(f"{here / 'spec.toml'}: changed since {name} was frozen (its hash differs from the manifest's)")
  with np.load(here / f"{split}.npz") as f:
    arrays = {k: f[k] for k in f.files}
  if content_hash(arrays) != m["splits"][split]["content_sha256"]:
    raise SpecError(f"{here / split}.npz: changed since {name} was frozen (its hash differs from the manifest's)")
  return arrays, with_horizon(load_spec(here / "spec.toml"), m["horizon"]), m


def stored_only(key):
  """The generator of a benchmark's env: its houses are stored, so drawing one is an error."""
  raise RuntimeError("a benchmark env plays its stored houses; it draws none")


def compare(stored: EnvParams, redrawn: EnvParams) -> dict:
  """{"episodes", "same", "changed": [the leaves that differ]} of stored tasks against ones drawn again: integer
  leaves exactly, float ones within ROUNDING (XLA's compile options alone move a spawn by one float32 ulp), a leaf
  of another shape wholly changed."""
  new = flat(redrawn)
  n = next(iter(new.values())).shape[0]
  same, changed = np.ones(n, bool), []
  for k, v in flat(stored).items():
    v, w = v[:n], new.get(k)
    if w is None or v.shape != w.shape:
      equal = np.zeros(n, bool)
    elif np.issubdtype(v.dtype, np.floating):
      equal = np.array([np.allclose(a, b, rtol=0.0, atol=ROUNDING, equal_nan=True) for a, b in zip(v, w)], bool)
    else:
      equal = np.array([np.array_equal(a, b) for a, b in zip(v, w)], bool)
    same &= equal
    if not equal.all():
      changed.append(k)
  return {"episodes": int(n), "same": int(same.sum()), "changed": changed}


def code_version() -> dict:
  """The jaxnav version and, where jaxnav runs from a git checkout of its own, its commit (and whether tracked files
  differ from it, the stored episode sets aside: a re-freeze removes them first); an installed copy inside some other
  repository records no commit."""
  here = Path(__file__).parent

  def git(*args):
    try:
      done = subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
      return None
    return done.stdout.strip() if done.returncode == 0 else None

  mine = git("rev-parse", "--show-toplevel") == str(here.parent.resolve())
  commit = git("rev-parse", "HEAD") if mine else None
  dirty = (
    bool(git("status", "--porcelain", "--untracked-files=no", "--", ":(top,exclude)jaxnav/benchmarks"))
    if commit
    else None
  )
  try:
    version = importlib.metadata.version("jaxnav")
  except importlib.metadata.PackageNotFoundError:
    version = "not installed"
  return {"jaxnav": version, "commit": commit, "dirty": dirty}


def seed_keys(key: int, seeds: int) -> jax.Array:
  """(seeds,) keys of a benchmark's sampled actions, one per trained seed: fold_in(key(the protocol's key), s)."""
  return jax.vmap(lambda s: jax.random.fold_in(jax.random.key(key), s))(jnp.arange(seeds))


def same_world(a: SceneSpec, b: SceneSpec) -> bool:
  """Whether two specs build the same houses, robot, sensor and actions (the name and horizon aside)."""

  def plain(x):  # arrays, also inside dicts and tuples, as nested lists
    if isinstance(x, dict):
      return {k: plain(v) for k, v in x.items()}
    return np.asarray(x).tolist() if isinstance(x, (np.ndarray, jax.Array, list, tuple)) else x

  def world(spec):
    return plain({**dataclasses.asdict(spec), "name": None, "actions": {**spec.actions, "max_steps": None}})

  return world(a) == world(b)


def protocol_of(cls, manifest: dict):
  """The protocol dataclass `cls` a manifest records (its JSON lists back to tuples)."""
  tuples = lambda v: tuple(map(tuples, v)) if isinstance(v, list) else v  # noqa: E731
  return cls(**{k: tuples(v) for k, v in manifest["protocol"].items()})


def checked_spec(path: Path, spec, frozen_spec: SceneSpec, name: str) -> SceneSpec:
  """The spec a run was trained in (workflow.run_spec); SpecError unless it builds the benchmark's houses."""
  spec = run_spec(Path(path), spec)
  if not same_world(spec, frozen_spec):
    raise SpecError(f"{path}: trained in houses of spec {spec.name!r}, not {name}'s (its spec.toml)")
  return spec


def row(name: str, split: str, agent: str, policy: str, shape: tuple, metrics: dict, **extra) -> dict:
  """One JSON results row: the benchmark and split, the agent and how it acted, its seeds and episodes (`shape`,
  (S, E)), its metrics, `extra` (outcomes, source, command, ...) and the code version."""
  seeds, episodes = shape
  head = {"benchmark": name, "split": split, "agent": agent, "policy": policy, "seeds": seeds, "episodes": episodes}
  return {**head, "metrics": metrics, **extra, "code": code_version()}


def cell(mean: float, ci: float | None, scale: float = 100) -> str:
  """'mean ± half-width' of a table cell (scaled: shares in %); no half-width where there is none."""
  return f"{scale * mean:.1f}" + (f" ± {scale * ci:.1f}" if ci is not None else "")


def short(code: dict) -> str:
  """A row's code version as a table shows it: the commit's first 7 digits, else the version."""
  return (code.get("commit") or code["jaxnav"])[:7]
