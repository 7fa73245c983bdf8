"""Shared CLI plumbing: bad input is one line naming the problem and exit code 2; TOML recipes as defaults."""
import argparse
import os
import tomllib
from pathlib import Path

# XLA's persistent compilation cache: a rerun of the same program skips XLA's compile (tracing remains).
COMPILE_CACHE = Path(os.environ.get("JAXNAV_COMPILE_CACHE", Path.home() / ".cache" / "jaxnav" / "xla"))


def add_compile_cache_flags(parser: argparse.ArgumentParser) -> None:
  parser.add_argument("--compile-cache", default=str(COMPILE_CACHE),
                      help="directory of XLA's persistent compilation cache (env JAXNAV_COMPILE_CACHE)")
  parser.add_argument("--no-compile-cache", action="store_true", help="compile everything afresh")


def enable_compile_cache(args) -> None:
  """Points jax at the cache directory unless --no-compile-cache; programs that compile in under a second are
  not worth a file."""
  if args.no_compile_cache:
    return
  import jax
  jax.config.update("jax_compilation_cache_dir", args.compile_cache)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


class ArgumentParser(argparse.ArgumentParser):
  """argparse without the usage dump on errors, and `--config recipe.toml` whose settings flags override."""

  def error(self, message):
    self.exit(2, f"{self.prog}: error: {message}\n")

  def parse_args(self, args=None, namespace=None):
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config")
    known, _ = pre.parse_known_args(args)
    if known.config:
      self.set_defaults(**self.recipe(known.config))
    return super().parse_args(args, namespace)

  def recipe(self, path: str) -> dict:
    """A TOML recipe's settings as parser defaults; keys are flag names (tables only group them)."""
    try:
      raw = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
      self.error(f"--config {path}: no such file")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
      self.error(f"--config {path}: not valid TOML ({e})")
    flat = {}
    for key, value in raw.items():
      flat.update(value if isinstance(value, dict) else {key: value})
    actions = {a.dest: a for a in self._actions}
    out = {}
    for key, value in flat.items():
      dest = key.replace("-", "_")
      action = actions.get(dest)
      if action is None or dest in ("help", "config"):
        self.error(f"--config {path}: unknown setting {key!r}")
      out[dest] = self._recipe_value(path, key, action, value)
    return out

  def _recipe_value(self, path, key, action, value):
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
      value = ",".join(value)  # lists of names are comma-separated flags
    if isinstance(action, argparse._StoreTrueAction):
      ok = isinstance(value, bool)
    elif action.type in (int, float):
      ok = isinstance(value, (int, float) if action.type is float else int) and not isinstance(value, bool)
    else:
      ok = isinstance(value, str)
    if not ok:
      kind = "true/false" if isinstance(action, argparse._StoreTrueAction) else getattr(action.type, "__name__", "str")
      self.error(f"--config {path}: {key} = {value!r} should be {kind}")
    if action.choices is not None and value not in action.choices:
      self.error(f"--config {path}: {key} = {value!r} is not one of {', '.join(map(str, action.choices))}")
    return value
