"""Graph layers of the prior-knowledge agents: the GTN's soft channel selection and meta-path products (Yun et al.
2019, as distil-adapt uses them), degree normalisations, and MGRL's Markov-network inference (a 2-layer GCN whose
softmax outputs give cosine joint probabilities) with its per-view distances to the target."""

import jax
import jax.numpy as jnp

from jaxnav.nn.layers import Layer, gcn_norm, glorot
from jaxnav.priors import nearest_depth

GTN_INIT = 0.1  # seongjunyun/Graph_Transformer_Networks: constant, so every edge type starts equally weighted


def without_self_loops(adj: jax.Array) -> jax.Array:
  return adj * (1.0 - jnp.eye(adj.shape[-1], dtype=adj.dtype))


def gtn_norm(adj: jax.Array, self_loops: bool = False) -> jax.Array:
  """The reference's `norm`: self-loops dropped (or made exactly I), each column divided by its sum, a zero
  sum giving zeros (its inf -> 0). adj: (..., N, N)."""
  adj = without_self_loops(adj) + (jnp.eye(adj.shape[-1], dtype=adj.dtype) if self_loops else 0.0)
  degree = adj.sum(-2, keepdims=True)
  return jnp.where(degree > 0, adj / jnp.where(degree > 0, degree, 1.0), 0.0)


def gt_conv(out_channels: int) -> Layer:
  """The GTN's soft edge-type selection: (K, N, N) -> (C_out, N, N), Σ_k softmax(W, over k)_ck A_k; no bias."""

  def init(key, edge_types):
    del key
    return {"w": jnp.full((out_channels, edge_types), GTN_INIT)}

  def apply(params, adj):
    return jnp.einsum("ck,knm->cnm", jax.nn.softmax(params["w"], axis=-1), adj)

  return Layer(init, apply)


def gtn_meta_paths(out_channels: int, layers: int) -> Layer:
  """The GTN's learnt meta-path adjacency: (K, N, N) -> (C_out, N, N). The first layer multiplies two soft
  selections, each later one multiplies the normalised product by another (paths of `layers` + 1 edges)."""
  convs = [gt_conv(out_channels) for _ in range(layers + 1)]

  def init(key, edge_types):
    return [c.init(k, edge_types) for c, k in zip(convs, jax.random.split(key, len(convs)))]

  def apply(params, adj):
    h = convs[0].apply(params[0], adj) @ convs[1].apply(params[1], adj)
    for conv, p in zip(convs[2:], params[2:]):
      h = gtn_norm(h) @ conv.apply(p, adj)
    return h

  return Layer(init, apply)


def gcn_adjacency(meta: jax.Array) -> jax.Array:
  """The aggregation of the GTN's per-channel GCN, `norm(H, add=True).t()` in the reference: self-loops made I,
  then D^-1 H̃ᵀ. (..., N, N)."""
  return jnp.swapaxes(gtn_norm(meta, self_loops=True), -1, -2)


def node_scores(classes: jax.Array, depth: jax.Array, nodes: int, max_range: float) -> jax.Array:
  """(..., N) the observation score of each object node: how near a ray sees it (1 at the robot, 0 unseen).
  classes, depth: (..., R); node n is scan class n + 2."""
  return jnp.maximum(1.0 - nearest_depth(classes, depth, nodes) / max_range, 0.0)


def scene_prior_gcn(widths: tuple[int, ...]) -> Layer:
  """Yang et al.'s scene-prior GCN (savn's models/gcn.py made small): GCN layers of `widths` then 1 per node over
  Â of the object graph, node features the node's score ⊕ its projected word vector; ReLU between, no bias.
  apply(params, adj (N, N), score (..., N), words (N, e)) -> (..., N). The first layer is linear in the score, so
  Â meets the (..., N) scores and the shared (N, f) words apart (no (..., N, e) tensor is built)."""

  def init(key, word_dim):
    ks = jax.random.split(key, len(widths) + 2)
    sizes = (word_dim,) + tuple(widths)
    return {
      "score": glorot(ks[0], (1, widths[0]))[0],
      "layers": [glorot(k, (a, b)) for k, a, b in zip(ks[1:], sizes, sizes[1:] + (1,))],
    }

  def apply(params, adj, score, words):
    a_hat = gcn_norm(adj)
    h = jax.nn.relu((score @ a_hat.T)[..., None] * params["score"] + a_hat @ (words @ params["layers"][0]))
    for w in params["layers"][1:-1]:  # Â unbatched against (..., N, f): one matmul, not one per sample
      h = jax.nn.relu(jnp.einsum("nm,...mf->...nf", a_hat, h @ w))
    return (h @ params["layers"][-1])[..., 0] @ a_hat.T

  return Layer(init, apply)


def gtn(channels: int, layers: int, width: int) -> Layer:
  """Distil-adapt's GTN: meta-path adjacencies learnt over the K edge types, a GCN of shared weight on each
  channel (node features: the score ⊕ the projected word vector), ReLU, one output per node and channel.
  apply(params, adj (K, N, N), score (..., N), words (N, e)) -> (..., C·N). The adjacencies depend on the
  parameters only: computed once per call, not per sample."""
  meta_paths = gtn_meta_paths(channels, layers)

  def init(key, edge_types, word_dim):
    ks = jax.random.split(key, 4)
    return {
      "meta": meta_paths.init(ks[0], edge_types),
      "score": glorot(ks[1], (1, width))[0],
      "w": glorot(ks[2], (word_dim, width)),
      "node_out": glorot(ks[3], (width, 1))[:, 0],
    }

  def apply(params, adj, score, words):
    adj_c = gcn_adjacency(meta_paths.apply(params["meta"], adj))  # (C, N, N)
    shared = (adj_c @ (words @ params["w"])).reshape(-1, width)  # (C·N, f)
    a = score @ adj_c.reshape(-1, adj_c.shape[-1]).T  # (..., C·N)
    # a (..., C·N) term per hidden unit, which XLA fuses into one pass over the batch: faster forward + backward
    # on a CPU than a (..., C·N, f) tensor whose narrow f is the innermost axis (eval/bench/README.md, GTN layer)
    return sum(params["node_out"][i] * jax.nn.relu(a * params["score"][i] + shared[:, i]) for i in range(width))

  return Layer(init, apply)


def mgrl_gcn(hidden: int, out_dim: int) -> Layer:
  """MGRL's inference G(A, X) = softmax(Â ReLU(Â X ω0) ω1), Â = D^-1/2 (A + I) D^-1/2: node embeddings
  (N, out_dim) on the simplex, so their cosines lie in [0, 1] (MGRL's joint probabilities)."""

  def init(key, in_dim):
    k0, k1 = jax.random.split(key)
    return {"w0": glorot(k0, (in_dim, hidden)), "w1": glorot(k1, (hidden, out_dim))}

  def apply(params, x, adj):
    a_hat = gcn_norm(adj)
    h = jax.nn.relu(a_hat @ (x @ params["w0"]))
    return jax.nn.softmax(a_hat @ (h @ params["w1"]), axis=-1)

  return Layer(init, apply)


def target_distances(embeddings: jax.Array) -> jax.Array:
  """(N, N) MGRL's relative distances 1 − cos(h_i, h_j) between every pair of node embeddings (N, d), computed as
  |u_i − u_j|² / 2 of the unit vectors (the same number without 1 − cos's cancellation near 0)."""
  unit = embeddings / jnp.maximum(jnp.linalg.norm(embeddings, axis=-1, keepdims=True), 1e-8)
  return 0.5 * jnp.sum(jnp.square(unit[:, None] - unit[None]), -1)


def standardised(distance: jax.Array) -> jax.Array:
  """(..., N) distances as z-scores over the N nodes (each row its own mean and spread). MGRL's softmax embeddings
  start near uniform, so their distances spread over ~1e-4 and read as constant beside the other inputs; as
  z-scores the same ordering of objects (which is nearer the target) has unit spread from the first update."""
  mean = distance.mean(-1, keepdims=True)
  return (distance - mean) / (distance.std(-1, keepdims=True) + 1e-9)


def view_distances(visible: jax.Array, distance: jax.Array) -> jax.Array:
  """MGRL's d0, d1, d2: per view, the distance to the target of the nearest (in the graph) object it sees; the
  largest distance of any node where a view sees no object (MGRL's Fig. 3; its text says 0, which would read as
  'at the target'). visible: (..., 3, N) bool, distance: (..., N) -> (..., 3)."""
  farthest = distance.max(-1, keepdims=True)  # (..., 1)
  return jnp.min(jnp.where(visible, distance[..., None, :], farthest[..., None]), -1)
