"""Flax-free pytree dataclasses: array fields are leaves, `static=True` fields are treedef."""

import dataclasses
from typing import Any

import jax


def field(*, static: bool = False, **kwargs) -> Any:
  """A dataclass field; `static=True` keeps it out of the leaves (hashed into the treedef)."""
  return dataclasses.field(metadata={"static": static}, **kwargs)


def dataclass(cls):
  """Frozen dataclass registered as a pytree, with `.replace(**changes)`."""
  cls = dataclasses.dataclass(frozen=True)(cls)
  data, meta = [], []
  for f in dataclasses.fields(cls):
    (meta if f.metadata.get("static", False) else data).append(f.name)
  jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)
  cls.replace = lambda self, **changes: dataclasses.replace(self, **changes)
  return cls
