"""Configs as the one source of flags: frozen dataclasses whose fields (default + help) become kebab-case flags and
recipe keys; TOML recipes as parser defaults; bad input is one line naming the problem and exit code 2.

Why argparse generated from `dataclasses.fields` rather than tyro: no new dependency, recipes map one to one onto
flag names, and nested configs (shared parts such as a task's splits) flatten into plain flags without prefixes,
so every flag and recipe key of earlier versions keeps its name.
"""

import argparse
import dataclasses
import os
import tomllib
from pathlib import Path

# XLA's persistent compilation cache: a rerun of the same program skips XLA's compile (tracing remains).
COMPILE_CACHE = Path(os.environ.get("JAXNAV_COMPILE_CACHE", Path.home() / ".cache" / "jaxnav" / "xla"))


def option(default=None, help: str = "", *, min=None, choices=None, factory=None):
  """A config field: its default, help text, and (optionally) the least value or the choices a flag accepts.
  `factory` makes the default of a nested config."""
  meta = {"help": help, "min": min, "choices": choices}
  if factory is not None:
    return dataclasses.field(default_factory=factory, metadata=meta)
  return dataclasses.field(default=default, metadata=meta)


def flat_fields(cls, instance=None):
  """[(field, default)] of a config class, nested configs flattened (their fields are flags of their own)."""
  instance = cls() if instance is None else instance
  out = []
  for f in dataclasses.fields(cls):
    value = getattr(instance, f.name)
    if dataclasses.is_dataclass(value):
      out += flat_fields(type(value), value)
    else:
      out.append((f, value))
  return out


def flag(name: str) -> str:
  return "--" + name.replace("_", "-")


def add_flags(parser: argparse.ArgumentParser, cls, title: str | None = None) -> None:
  """One flag per (flattened) field of `cls`, with its default and help; tuples of names are comma-separated."""
  group = parser.add_argument_group(title) if title else parser
  for f, default in flat_fields(cls):
    text = f.metadata.get("help") or f.name
    kw = {"help": text.replace("%", "%%"), "dest": f.name}  # argparse formats help with %: a literal % is %%
    if f.type is bool:
      group.add_argument(flag(f.name), action=argparse.BooleanOptionalAction, default=default, **kw)
    elif f.type is tuple:
      group.add_argument(flag(f.name), default=",".join(default), **kw)
    else:
      kind = f.type if f.type in (int, float) else str  # str, or an optional path (default None)
      group.add_argument(flag(f.name), type=kind, default=default, choices=f.metadata.get("choices"), **kw)


def build(cls, values: dict, base=None):
  """The config of `cls` from flag values by field name (nested configs from the same flat namespace, on top of
  their own defaults, e.g. MamlConfig's Splits)."""
  base = cls() if base is None else base
  kwargs = {}
  for f in dataclasses.fields(cls):
    nested = getattr(base, f.name)
    if dataclasses.is_dataclass(nested):
      kwargs[f.name] = build(type(nested), values, nested)
    elif f.name in values:
      value = values[f.name]
      kwargs[f.name] = tuple(v.strip() for v in value.split(",") if v.strip()) if f.type is tuple else value
  return dataclasses.replace(base, **kwargs)


def regroup(cls, base, data: dict) -> dict:
  """An asdict'ed config `data` of `cls` with its top-level keys that name a field of a nested config moved into it
  (flags are flat, so the names are unique): a config written before those fields were grouped (text-MAML's
  Settings) reads as it did."""
  names, data = {f.name for f in dataclasses.fields(cls)}, dict(data)
  for f in dataclasses.fields(cls):
    nested = getattr(base, f.name)
    if dataclasses.is_dataclass(nested):
      inner = {g.name for g in dataclasses.fields(nested)}
      moved = {k: data.pop(k) for k in [k for k in data if k not in names and k in inner]}
      if moved:
        data[f.name] = {**data.get(f.name, {}), **moved}
  return data


def from_dict(cls, data: dict, base=None):
  """A config from its `dataclasses.asdict` (JSON round-tripped: lists back to tuples; older flat layouts regrouped);
  TypeError if foreign."""
  base = cls() if base is None else base
  data = regroup(cls, base, data)
  unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
  if unknown:
    raise TypeError(f"{cls.__name__} has no field {sorted(unknown)[0]!r}")
  kwargs = {}
  for f in dataclasses.fields(cls):
    if f.name not in data:
      continue
    value, nested = data[f.name], getattr(base, f.name)
    if dataclasses.is_dataclass(nested):
      value = from_dict(type(nested), value, nested)
    kwargs[f.name] = tuple(value) if f.type is tuple else value
  return dataclasses.replace(base, **kwargs)


def with_field(cfg, name: str, value):
  """cfg with its field `name` set, at whatever depth of nested configs it lives (flag names are unique); KeyError
  if the config has no such field."""
  for f in dataclasses.fields(cfg):
    nested = getattr(cfg, f.name)
    if f.name == name:
      return dataclasses.replace(cfg, **{name: value})
    if dataclasses.is_dataclass(nested):
      try:
        return dataclasses.replace(cfg, **{f.name: with_field(nested, name, value)})
      except KeyError:
        continue
  raise KeyError(name)


def check_minimums(cfg) -> None:
  """Raises ValueError naming the first field below its least value (by its flag, as the user typed it)."""
  for f in dataclasses.fields(cfg):
    value = getattr(cfg, f.name)
    if dataclasses.is_dataclass(value):
      check_minimums(value)
    elif f.metadata.get("min") is not None and value < f.metadata["min"]:
      raise ValueError(f"{flag(f.name)} must be at least {f.metadata['min']}, got {value}")


def add_compile_cache_flags(parser: argparse.ArgumentParser) -> None:
  parser.add_argument(
    "--compile-cache",
    default=str(COMPILE_CACHE),
    help="directory of XLA's persistent compilation cache (env JAXNAV_COMPILE_CACHE)",
  )
  parser.add_argument("--no-compile-cache", action="store_true", help="compile everything afresh")


def enable_compile_cache(args) -> None:
  """Points jax at the cache directory unless --no-compile-cache; programs that compile in under a second are
  not worth a file."""
  if args.no_compile_cache:
    return
  import jax

  jax.config.update("jax_compilation_cache_dir", args.compile_cache)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def read_recipe(path: str, fail) -> dict:
  """A TOML recipe's settings {key: value}, tables flattened (they only group); `fail(message)` exits."""
  try:
    raw = tomllib.loads(Path(path).read_text())
  except FileNotFoundError:
    fail(f"--config {path}: no such file")
  except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
    fail(f"--config {path}: not valid TOML ({e})")
  flat = {}
  for key, value in raw.items():
    flat.update(value if isinstance(value, dict) else {key: value})
  return flat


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
    actions = {a.dest: a for a in self._actions}
    out = {}
    for key, value in read_recipe(path, self.error).items():
      dest = key.replace("-", "_")
      action = actions.get(dest)
      if action is None or dest in ("help", "config"):
        self.error(f"--config {path}: unknown setting {key!r}")
      out[dest] = self._recipe_value(path, key, action, value)
    return out

  def _recipe_value(self, path, key, action, value):
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
      value = ",".join(value)  # lists of names are comma-separated flags
    switch = isinstance(action, (argparse._StoreTrueAction, argparse.BooleanOptionalAction))  # a true/false flag
    if switch:
      ok = isinstance(value, bool)
    elif action.type in (int, float):
      ok = isinstance(value, (int, float) if action.type is float else int) and not isinstance(value, bool)
    else:
      ok = isinstance(value, str)
    if not ok:
      kind = "true/false" if switch else getattr(action.type, "__name__", "str")
      self.error(f"--config {path}: {key} = {value!r} should be {kind}")
    if action.choices is not None and value not in action.choices:
      self.error(f"--config {path}: {key} = {value!r} is not one of {', '.join(map(str, action.choices))}")
    return value
