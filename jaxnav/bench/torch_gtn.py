"""The graph-agents bench's PyTorch peer: distil-adapt's GTN layer written as seongjunyun/Graph_Transformer_Networks
writes it (GTConv, GTLayer, `norm`, the per-channel `gcn_conv`), batched over the training samples."""

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


class GTConv(nn.Module):
  """softmax(W, over edge types)-weighted sum of the K adjacencies: (K, N, N) -> (C, N, N)."""

  def __init__(self, edge_types: int, channels: int):
    super().__init__()
    self.weight = nn.Parameter(torch.full((channels, edge_types), 0.1))

  def forward(self, adj):
    return torch.sum(adj[None] * F.softmax(self.weight, dim=1)[:, :, None, None], dim=1)


class GTLayer(nn.Module):
  def __init__(self, edge_types: int, channels: int, first: bool):
    super().__init__()
    self.first = first
    self.conv1 = GTConv(edge_types, channels)
    if first:
      self.conv2 = GTConv(edge_types, channels)

  def forward(self, adj, h=None):
    if self.first:
      return torch.bmm(self.conv1(adj), self.conv2(adj))
    return torch.bmm(h, self.conv1(adj))


def norm(h, add: bool = False):
  """The reference's `norm` for each channel: transpose, drop the diagonal (or set it to 1), D^-1 on the left
  (inf -> 0), transpose back. h: (C, N, N)."""
  eye = torch.eye(h.shape[-1], dtype=h.dtype)
  h = h.transpose(1, 2) * (1 - eye) + (eye if add else 0)
  deg_inv = h.sum(2).pow(-1)
  deg_inv[torch.isinf(deg_inv)] = 0
  return (deg_inv[:, :, None] * h).transpose(1, 2)


class GTN(nn.Module):
  """The GTN layer of jaxnav's gtn agents: forward(score (S, N), words (N, e)) -> (S, C·N). Node features are the
  concatenation [score, word] per node and sample; the GCN weight is shared by the channels; ReLU per channel,
  then one output per node."""

  def __init__(self, adj: np.ndarray, word_dim: int, channels: int, layers: int, width: int):
    super().__init__()
    self.register_buffer("adj", torch.from_numpy(np.array(adj, np.float32)), persistent=False)
    k = self.adj.shape[0]
    self.layers = nn.ModuleList([GTLayer(k, channels, first=i == 0) for i in range(layers)])
    self.weight = nn.Parameter(torch.empty(1 + word_dim, width))
    self.node_out = nn.Parameter(torch.empty(width))
    nn.init.xavier_uniform_(self.weight)
    nn.init.normal_(self.node_out)

  def forward(self, score, words):
    h = None
    for i, layer in enumerate(self.layers):
      h = layer(self.adj) if i == 0 else layer(self.adj, norm(h))
    x = torch.cat([score[..., None], words.expand(score.shape + words.shape[-1:])], -1)  # (S, N, 1 + e)
    xw = x @ self.weight  # (S, N, f)
    out = [F.relu(norm(h[c : c + 1], add=True)[0].t() @ xw) for c in range(h.shape[0])]  # the reference's gcn_conv
    return (torch.stack(out, -3) @ self.node_out).flatten(-2)  # (S, C·N)


def load_jax_params(model: GTN, params) -> None:
  """Copies jaxnav's graph.gtn parameters into the peer: meta-path convs in order, [score; word] weight."""
  convs = [model.layers[0].conv1, model.layers[0].conv2] + [layer.conv1 for layer in model.layers[1:]]
  with torch.no_grad():
    for conv, p in zip(convs, params["meta"]):
      conv.weight.copy_(torch.from_numpy(np.array(p["w"])))
    model.weight.copy_(torch.from_numpy(np.concatenate([np.asarray(params["score"])[None], np.asarray(params["w"])])))
    model.node_out.copy_(torch.from_numpy(np.asarray(params["node_out"])))
