"""Checkpoints: round trip, atomic replacement, refusal of foreign, corrupt and pickled files."""

import numpy as np
import pytest

from jaxnav import checkpoint

TREE = {"w": np.arange(6, dtype=np.float32).reshape(2, 3), "b": {"x": np.int32(3)}}


def test_round_trip(tmp_path):
  path = checkpoint.save(tmp_path / "c.npz", TREE, {"task": "keys", "n": 1})
  tree, meta = checkpoint.load(path, TREE)
  np.testing.assert_array_equal(tree["w"], TREE["w"])
  assert meta == {"task": "keys", "n": 1}
  assert tree["b"]["x"] == 3 and checkpoint.read_meta(path)["task"] == "keys" and not list(tmp_path.glob("*.tmp"))


def test_refusals(tmp_path):
  path = checkpoint.save(tmp_path / "c.npz", TREE, {})
  with pytest.raises(checkpoint.CheckpointError, match="structure differs"):
    checkpoint.load(path, {"w": TREE["w"]})
  with pytest.raises(checkpoint.CheckpointError, match="this config needs"):
    checkpoint.load(path, {"w": np.zeros((3, 3), np.float32), "b": {"x": np.int32(0)}})
  with pytest.raises(checkpoint.CheckpointError, match="no such checkpoint"):
    checkpoint.load(tmp_path / "missing.npz", TREE)
  (tmp_path / "junk.npz").write_bytes(b"not a zip")
  with pytest.raises(checkpoint.CheckpointError, match="not a readable checkpoint"):
    checkpoint.read_meta(tmp_path / "junk.npz")
  np.savez(tmp_path / "foreign.npz", header=np.frombuffer(b'{"format": "other"}', np.uint8))
  with pytest.raises(checkpoint.CheckpointError, match="not a jaxnav checkpoint"):
    checkpoint.read_meta(tmp_path / "foreign.npz")


def test_pickled_payload_is_refused(tmp_path):
  path = checkpoint.save(tmp_path / "c.npz", TREE, {})
  header = np.load(path)["header"]
  np.savez(tmp_path / "evil.npz", header=header, leaf_0=np.array([{"code": "x"}], dtype=object), leaf_1=np.int32(1))
  with pytest.raises(checkpoint.CheckpointError, match="pickled"):
    checkpoint.load(tmp_path / "evil.npz", TREE)
