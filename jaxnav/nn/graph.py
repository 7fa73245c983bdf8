"""Graph layers of the prior-knowledge agents: the GTN's soft channel selection and meta-path products (Yun et al.
2019, as distil-adapt uses them), degree normalisations, and MGRL's Markov-network inference (a 2-layer GCN whose
softmax outputs give cosine joint probabilities) with its per-view distances to the target."""
import jax
import jax.numpy as jnp

from jaxnav.nn.layers import Layer, gcn_norm, glorot

GTN_INIT = 0.1  # seongjunyun/Graph_Transformer_Networks: constant, so every edge type starts equally weighted


def row_normalise(adj: jax.Array) -> jax.Array:
  """D^-1 A, rows of no degree left zero (the GTN's `norm`: inf -> 0). adj: (..., N, N)."""
  degree = adj.sum(-1, keepdims=True)
  return jnp.where(degree > 0, adj / jnp.where(degree > 0, degree, 1.0), 0.0)


def without_self_loops(adj: jax.Array) -> jax.Array:
  return adj * (1.0 - jnp.eye(adj.shape[-1], dtype=adj.dtype))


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
  selections, each later one multiplies by another (paths of `layers` + 1 edges); between layers the product is
  row-normalised without self-loops, as the reference does."""
  convs = [gt_conv(out_channels) for _ in range(layers + 1)]

  def init(key, edge_types):
    return [c.init(k, edge_types) for c, k in zip(convs, jax.random.split(key, len(convs)))]

  def apply(params, adj):
    h = convs[0].apply(params[0], adj) @ convs[1].apply(params[1], adj)
    for conv, p in zip(convs[2:], params[2:]):
      h = row_normalise(without_self_loops(h)) @ conv.apply(p, adj)
    return row_normalise(without_self_loops(h))
  return Layer(init, apply)


def gcn_adjacency(meta: jax.Array) -> jax.Array:
  """Before the per-channel GCN: self-loops added back, then D^-1 (the reference's GCN input). (..., N, N)."""
  return row_normalise(without_self_loops(meta) + jnp.eye(meta.shape[-1], dtype=meta.dtype))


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
  """(N, N) MGRL's relative distances 1 − cos(h_i, h_j) between every pair of node embeddings (N, d)."""
  unit = embeddings / jnp.maximum(jnp.linalg.norm(embeddings, axis=-1, keepdims=True), 1e-8)
  return 1.0 - unit @ unit.T


def view_distances(visible: jax.Array, distance: jax.Array) -> jax.Array:
  """MGRL's d0, d1, d2: per view, the distance to the target of the nearest (in the graph) object it sees; 1, the
  largest distance, where a view sees no object (MGRL's Fig. 3; its text says 0, which would read as 'at the
  target'). visible: (..., 3, N) bool, distance: (..., N) -> (..., 3)."""
  return jnp.min(jnp.where(visible, distance[..., None, :], 1.0), -1)
