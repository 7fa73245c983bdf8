"""The navigation actor-critic (SAVN's shape): a ray-scan encoder with the target's word vector, an LSTM (or
feed-forward) core, policy and value heads. Batch dimensions are free: obs leaves are (..., per-env shape)."""
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import semantics
from jaxnav.nn.layers import dense, lstm
from jaxnav.spec import SceneSpec

CORES = ("lstm", "ff")
RAY_FEATURES = 8  # per ray, from its class, depth and target cosine by one layer shared by every ray


class ActorCritic(NamedTuple):
  """init(key) -> params; apply(params, carry, obs, prev_action) -> (carry, logits (..., A), value (...));
  initial_carry(batch_shape) -> zeros; reset(carry, done (...)) -> carry zeroed where an episode begins."""
  init: Callable
  apply: Callable
  initial_carry: Callable
  reset: Callable


def class_tables(spec: SceneSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """(class features (C, 2 + D), target word vectors (T, D), cosine of each class's word with each target's
  (C, T)). Class ids as the scan reports them: 0 nothing, 1 wall, then furniture, then targets; nothing and wall
  are one-hot bits without a word."""
  furniture, targets = semantics.class_vectors(spec)
  words = np.concatenate([np.zeros((2, targets.shape[1])), furniture, targets]).astype(np.float32)
  bits = np.zeros((len(words), 2), np.float32)
  bits[0, 0] = bits[1, 1] = 1.0
  unit = lambda v: v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-8)  # noqa: E731
  return np.concatenate([bits, words], 1), targets.astype(np.float32), (unit(words) @ unit(targets).T)


def make_actor_critic(spec: SceneSpec, num_actions: int, hidden: int = 64, core: str = "lstm",
                      class_dim: int = 16) -> ActorCritic:
  """Inputs: per ray its depth, a learned projection of its class's word vector and that word's cosine with
  the target's (what lets held-out targets be tried at all); MGRL's left/front/right class bits and the best
  target cosine in each view; BRM's room bits; the target's projected word vector; the previous action (one-hot,
  with an extra 'none' at an episode's start)."""
  if core not in CORES:
    raise ValueError(f"core {core!r} is unknown (choose from {', '.join(CORES)})")
  classes, target_words, cosine = map(jnp.asarray, class_tables(spec))
  rays, max_range = spec.sensor["rays"], spec.sensor["max_range"]
  num_classes = classes.shape[0]
  project, target_project = dense(class_dim, bias=False), dense(class_dim, bias=False)
  ray_unit, ray_layer, mix = dense(RAY_FEATURES), dense(hidden), dense(hidden)
  cell = lstm(hidden)
  policy_head, value_head = dense(num_actions), dense(1)
  mix_in = hidden + 3 * num_classes + 3 + spec.num_rooms + class_dim + num_actions + 1

  def init(key):
    ks = jax.random.split(key, 8)
    params = {"project": project.init(ks[0], classes.shape[1]),
              "target_project": target_project.init(ks[1], target_words.shape[1]),
              "ray_unit": ray_unit.init(ks[7], class_dim + 2), "rays": ray_layer.init(ks[2], rays * RAY_FEATURES),
              "mix": mix.init(ks[3], mix_in),
              "policy": policy_head.init(ks[5], hidden), "value": value_head.init(ks[6], hidden)}
    params["policy"]["w"] = params["policy"]["w"] * 0.01  # a near-uniform first policy (PPO practice)
    if core == "lstm":
      params["core"] = cell.init(ks[4], hidden)
    return params

  def apply(params, carry, obs, prev_action):
    # projections of the class tables once per call, not per env: (C, e) and (T, e)
    embedded = project.apply(params["project"], classes)
    targets = target_project.apply(params["target_project"], target_words)
    target = obs["target"]                                           # (...)
    sim = cosine.T[target]                                           # (..., C)
    cls = obs["classes"].astype(jnp.int32)                           # (..., R)
    ray = jnp.concatenate([embedded[cls], (obs["depth"] / max_range)[..., None],
                           jnp.take_along_axis(sim, cls, -1)[..., None]], -1)  # (..., R, e + 2)
    ray = jax.nn.relu(ray_unit.apply(params["ray_unit"], ray))       # (..., R, RAY_FEATURES)
    ray = jax.nn.relu(ray_layer.apply(params["rays"], ray.reshape(ray.shape[:-2] + (-1,))))
    views = obs["views"].astype(jnp.float32)                         # (..., 3, C)
    view_sim = jnp.max(views * sim[..., None, :] - (1 - views), -1)  # (..., 3): −1 where a view sees nothing
    x = jnp.concatenate([ray, views.reshape(views.shape[:-2] + (-1,)), view_sim,
                         obs["room"].astype(jnp.float32),
                         targets[target],
                         jax.nn.one_hot(prev_action, num_actions + 1)], -1)
    x = jax.nn.relu(mix.apply(params["mix"], x))
    if core == "lstm":
      carry = cell.apply(params["core"], carry, x)
      x = carry[0]
    return carry, policy_head.apply(params["policy"], x), value_head.apply(params["value"], x)[..., 0]

  def initial_carry(shape):
    return (jnp.zeros(shape + (hidden,)),) * 2 if core == "lstm" else ()

  def reset(carry, done):
    return jax.tree_util.tree_map(lambda c: jnp.where(done[..., None], 0.0, c), carry)

  return ActorCritic(init, apply, initial_carry, reset)
