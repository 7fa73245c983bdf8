"""The keys paper's policy: one GCN layer over the semantic map, a target embedding, and a 3-layer head per node.

Z = ReLU(Â Y Θ), z_target = ReLU(y_target Θ), logit_i = f3(f2(f1([z_i; z_target]))) with 128→64→32→1 and
ReLU; landmark logits are −100 so that only poses are goals. One network for every target class.
"""

import jax
import jax.numpy as jnp

from jaxnav import nn
from jaxnav.tasks.keys.env import KeysTask

HIDDEN = 64
HEAD = nn.mlp((64, 32, 1))  # f1, f2, f3 (initialised as one MLP; f1 then stored split, see init)
HEAD_TAIL = nn.mlp((32, 1))  # f3(f2(·)): params["head"]
LANDMARK_LOGIT = -100.0


def init(key: jax.Array, embed_dim: int) -> dict:
  """Θ is stored transposed, (64, D): Θᵀ Vᵀ is one (A·64 × D) · (D × F) matmul over vmapped agents, and dΘᵀ
  comes out in the layout it is stored in (no transposes of Θ in the training step); f1 is stored as its node and
  target halves, so neither is sliced out of one matrix (and its gradient scattered back) at every step."""
  k_theta, k_head = jax.random.split(key)
  first, *rest = HEAD.init(k_head, 2 * HIDDEN)
  f1 = {"w_z": first["w"][:HIDDEN], "w_t": first["w"][HIDDEN:], "b": first["b"]}
  return {"theta_t": nn.glorot(k_theta, (embed_dim, HIDDEN)).T, "f1": f1, "head": rest}


def pose_embeddings(params, task: KeysTask, class_vectors: jax.Array) -> jax.Array:
  """(P, 64): the pose rows of Z = ReLU(Â Y Θ).

  Pose nodes have zero features, so (Â Y Θ)_pose = Â[pose, landmark] Y_landmark Θ exactly, and Y_landmark is a
  one-hot class matrix times the vocabulary: (Â[pose, landmark] onehot) (V Θ). Θ projects the (F, D) vocabulary
  once (F·D·64 flops, not N·D·64); the (P, F) class-count matrix is data, so the backward pass is two matmuls —
  no scatter, which XLA runs element by element on CPU. Landmark rows of Z are never used (fixed logits).
  """
  p = task.n_pose
  d_inv_sqrt = jax.lax.rsqrt(task.adj.sum(-1) + 1.0)  # degrees of A + I, as nn.gcn_norm
  a_pose_landmark = d_inv_sqrt[:p, None] * task.adj[:p, p:] * d_inv_sqrt[None, p:]  # (P, S): no self-loops here
  classes = jax.nn.one_hot(task.node_class[p:], class_vectors.shape[0])  # (S, F); empty slots (-1) are zero rows
  projected_t = params["theta_t"] @ class_vectors.T  # (64, F)
  return jax.nn.relu(jnp.einsum("pf,hf->ph", a_pose_landmark @ classes, projected_t))


def logits(params, task: KeysTask, class_vectors: jax.Array, target_vectors: jax.Array) -> jax.Array:
  """(N,) node logits for this map and target: f3(f2(f1([z_i; z_target]))) on poses, −100 on landmarks."""
  z = pose_embeddings(params, task, class_vectors)  # (P, 64)
  z_target = jax.nn.relu(params["theta_t"] @ target_vectors[task.target])  # (64,)
  f1 = params["f1"]
  # f1([z_i; z_t]) = z_i W_z + (z_t W_t + b): the target half once per map instead of once per node
  h = jax.nn.relu(z @ f1["w_z"] + (z_target @ f1["w_t"] + f1["b"]))  # (P, 64)
  out = HEAD_TAIL.apply(params["head"], h)[:, 0]  # (P,)
  return jnp.concatenate([out, jnp.full(task.node_class.shape[0] - task.n_pose, LANDMARK_LOGIT)])
