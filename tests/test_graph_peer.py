"""The graph-agents bench's PyTorch GTN computes what jaxnav's does: from the same parameters and inputs, the same
outputs and the same gradients of every parameter."""

import numpy as np
import pytest

from jaxnav.bench.graph_agents import gtn_inputs, jax_gtn_step
from jaxnav.spec import default_spec

torch = pytest.importorskip("torch")  # a bench-only extra
from jaxnav.bench.graph_agents import torch_gtn_step  # noqa: E402 - imports torch

TOL = dict(rtol=1e-4, atol=1e-5)  # float32 on both sides, summed in different orders


@pytest.mark.parametrize("seed", [0, 1])
def test_torch_gtn_matches_jaxnav(seed):
  spec = default_spec()
  rng = np.random.default_rng(seed)
  n = spec.num_furniture + spec.num_targets
  adj = (rng.random((spec.num_rooms + 1, n, n)) < 0.1).astype(np.float32)
  layer, params, adj, scores, words, cotangent = gtn_inputs(adj, 12, 16, seed)
  out, grads = jax_gtn_step(layer, params, adj, scores, words, cotangent)(params)
  step, model = torch_gtn_step(params, adj, scores, words, cotangent, threads=1)
  np.testing.assert_allclose(step().detach().numpy(), out, **TOL)
  convs = [model.layers[0].conv1, model.layers[0].conv2]
  for conv, g in zip(convs, grads["meta"]):
    np.testing.assert_allclose(conv.weight.grad.numpy(), g["w"], **TOL)
  weight = np.concatenate([np.asarray(grads["score"])[None], np.asarray(grads["w"])])
  np.testing.assert_allclose(model.weight.grad.numpy(), weight, **TOL)
  np.testing.assert_allclose(model.node_out.grad.numpy(), grads["node_out"], **TOL)
  assert np.abs(weight).sum() > 0 and all(np.abs(c.weight.grad.numpy()).sum() > 0 for c in convs)
