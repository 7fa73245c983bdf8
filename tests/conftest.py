"""Shared, compiled-once fixtures: the default spec, env, and a batch of 1,024 sampled layouts."""
import os
import tempfile

# The CLIs' persistent compilation cache goes to a fresh folder for the session, not the user's ~/.cache.
os.environ.setdefault("JAXNAV_COMPILE_CACHE", tempfile.mkdtemp(prefix="jaxnav-test-xla-"))

import jax  # noqa: E402
import numpy as np
import pytest

from jaxnav.envs.objnav import ObjectNav
from jaxnav.layout import make_generator
from jaxnav.spec import default_spec


@pytest.fixture(scope="session")
def spec():
  return default_spec()


@pytest.fixture(scope="session")
def env(spec):
  return ObjectNav(spec)


@pytest.fixture(scope="session")
def sample_batch(spec):
  """jit(vmap(sample_layout)) under the seed-000 rules, compiled once for the whole session."""
  return jax.jit(jax.vmap(make_generator(spec, spec.ruleset("keys"))))


@pytest.fixture(scope="session")
def layouts(sample_batch):
  """1,024 layouts as numpy arrays."""
  batch = sample_batch(jax.random.split(jax.random.key(2026), 1024))
  return jax.tree_util.tree_map(np.asarray, batch)
