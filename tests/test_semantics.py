"""The committed word-vector table carries real semantic structure."""

import numpy as np
import pytest

from jaxnav.semantics import class_vectors, cosine, load_embeddings, vectors
from jaxnav.spec import SpecError


def test_table_covers_spec_and_is_normalised(spec):
  furniture, targets = class_vectors(spec)
  assert furniture.shape == (spec.num_furniture, 384) and targets.shape == (spec.num_targets, 384)
  np.testing.assert_allclose(np.linalg.norm(targets, axis=1), 1.0, rtol=1e-4)
  assert "MiniLM" in load_embeddings()[1]


@pytest.mark.parametrize(
  "a, near, far",
  [("cup", "glass", "sofa"), ("pants", "t-shirt", "milk"), ("fork", "knife", "bed"), ("milk", "juice", "socks")],
)
def test_semantic_neighbours(a, near, far):
  va, vn, vf = vectors([a, near, far])
  assert cosine(va, vn) > cosine(va, vf)


def test_missing_name_is_named():
  with pytest.raises(SpecError, match="'unicorn'"):
    vectors(["cup", "unicorn"])
