"""Seed 000's policy: one GCN layer over the semantic map, a target embedding, and a 3-layer head per node.

Z = ReLU(Â Y Θ), z_target = ReLU(y_target Θ), logit_i = f3(f2(f1([z_i; z_target]))) with 128→64→32→1 and
ReLU; landmark logits are −100 so that only poses are goals. One network for every target class.
"""
import jax
import jax.numpy as jnp

from jaxnav import nn
from jaxnav.envs.keys import KeysTask

HIDDEN = 64
HEAD = nn.mlp((64, 32, 1))
LANDMARK_LOGIT = -100.0


def init(key: jax.Array, embed_dim: int) -> dict:
  k_theta, k_head = jax.random.split(key)
  return {"theta": nn.glorot(k_theta, (embed_dim, HIDDEN)), "head": HEAD.init(k_head, 2 * HIDDEN)}


def node_embeddings(params, task: KeysTask, class_vectors: jax.Array) -> jax.Array:
  """(N, 64) Z. Θ projects the (F, D) vocabulary once; nodes gather their row (pose nodes: zero features)."""
  projected = class_vectors @ params["theta"]  # (F, 64): F·D·64 flops instead of N·D·64
  y_theta = jnp.where(task.node_class[:, None] >= 0, projected[jnp.maximum(task.node_class, 0)], 0.0)
  return jax.nn.relu(nn.gcn_norm(task.adj) @ y_theta)


def logits(params, task: KeysTask, class_vectors: jax.Array, target_vectors: jax.Array) -> jax.Array:
  """(N,) node logits for this map and target."""
  z = node_embeddings(params, task, class_vectors)
  z_target = jax.nn.relu(target_vectors[task.target] @ params["theta"])  # (64,)
  features = jnp.concatenate([z, jnp.broadcast_to(z_target, z.shape)], -1)  # (N, 128)
  out = HEAD.apply(params["head"], features)[:, 0]
  return jnp.where(task.node_class >= 0, LANDMARK_LOGIT, out)
