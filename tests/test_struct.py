"""The flax-free pytree dataclass."""

import jax
import jax.numpy as jnp
import pytest

from jaxnav import struct


@struct.dataclass
class Pair:
  a: jax.Array
  b: jax.Array
  name: str = struct.field(static=True, default="p")


def test_leaves_static_fields_and_replace():
  p = Pair(jnp.ones(2), jnp.zeros(3), name="x")
  assert len(jax.tree_util.tree_leaves(p)) == 2
  doubled = jax.jit(lambda q: jax.tree_util.tree_map(lambda v: 2 * v, q))(p)
  assert doubled.name == "x" and float(doubled.a.sum()) == 4.0
  q = p.replace(b=jnp.ones(3))
  assert float(q.b.sum()) == 3.0 and float(p.b.sum()) == 0.0
  stacked = jax.vmap(lambda k: Pair(k * jnp.ones(2), k * jnp.ones(3)))(jnp.arange(4.0))
  assert stacked.a.shape == (4, 2) and stacked.name == "p"
  with pytest.raises(Exception):
    p.a = jnp.zeros(2)  # frozen
