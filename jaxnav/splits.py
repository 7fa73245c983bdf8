"""The embodied splits (as distil-adapt's and SAVN's): training houses with trained targets, unseen houses, and held-out
target classes in unseen houses; every episode's optimal path length for SPL.

A house is named by its layout seed: task `s` of a split is `ObjectNav.sample_params(fold_in(ROOT, s), targets)`,
the house and the target class both drawn from that key. Training uses seeds [0, pool); the unseen splits start at
`unseen_seed`, so they never meet a training house.
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.envs.objnav import EnvParams, ObjectNav
from jaxnav.layout import make_grid, spawn_distance
from jaxnav.spec import SceneSpec, SpecError

SPLITS = ("seen_scenes", "unseen_scenes", "unseen_targets")
HELD_OUT_TARGETS = ("spoon", "juice", "socks", "keys")  # the default unseen target classes (the keys paper's four)
ROOT = 2019  # the root key of every layout seed


def held_out(spec: SceneSpec, names, minimum: int = 0) -> np.ndarray:
  """(T,) bool: the held-out target classes `names` (at least `minimum`, and never all); SpecError naming the
  problem."""
  unknown = [n for n in names if n not in spec.target_names]
  if unknown:
    raise SpecError(
      f"--held-out-targets: held-out target {unknown[0]!r} is not a target class of the spec "
      f"(choose from {', '.join(spec.target_names)})"
    )
  mask = np.isin(spec.target_names, names)
  if mask.all():
    raise SpecError("--held-out-targets: every target class is held out, nothing is left to train on")
  if mask.sum() < minimum:
    raise SpecError(
      f"--held-out-targets: held-out targets must be {minimum}..{spec.num_targets - 1} classes, "
      f"got {int(mask.sum())}"
    )
  return mask


def layout_keys(first: int, n: int) -> jax.Array:
  """(n,) keys of layout seeds first .. first + n − 1."""
  return jax.vmap(lambda s: jax.random.fold_in(jax.random.key(ROOT), s))(first + jnp.arange(n))


def training_params(env: ObjectNav, unseen: np.ndarray, n: int) -> EnvParams:
  """The first n training tasks (layout seeds 0 .. n − 1, targets not `unseen` ((T,) bool)): EnvParams (n, ...)."""
  return jax.vmap(lambda k: env.sample_params(k, ~unseen))(layout_keys(0, n))


def split_seeds(split: str, unseen: np.ndarray, unseen_seed: int) -> tuple[int, np.ndarray]:
  """(first layout seed, allowed targets (T,) bool) of a split: seen_scenes are the training tasks (seeds 0 ..,
  trained targets), unseen_scenes the unseen seeds with trained targets, unseen_targets the same seeds with held-out
  ones."""
  first = 0 if split == "seen_scenes" else unseen_seed
  return first, np.asarray(unseen if split == "unseen_targets" else ~unseen)


def seeded_tasks(env: ObjectNav, first, n: int, allowed) -> EnvParams:
  """(n,) tasks of layout seeds first .. first + n − 1, targets among `allowed` (T,); `first` and `allowed` may be
  traced, so that one compiled program draws every split."""
  return jax.vmap(lambda k: env.sample_params(k, jnp.asarray(allowed)))(layout_keys(first, n))


def split_tasks(env: ObjectNav, split: str, n: int, unseen: np.ndarray, unseen_seed: int) -> EnvParams:
  """(n,) tasks of a split (see split_seeds)."""
  first, allowed = split_seeds(split, unseen, unseen_seed)
  return seeded_tasks(env, first, n, allowed)


def optimal_distance(spec: SceneSpec, params: EnvParams) -> jax.Array:
  """() metres along the roadmap from the spawn to the approach pose of the nearest instance of the target (one
  task; vmap for a batch). The anchor of SPL (Anderson et al. 2018)."""
  layout = params.layout
  dist = spawn_distance(layout, make_grid(spec))  # (N,)
  slots = layout.approach_node(layout.target_furn)  # (T,) nodes beside each target slot
  mine = layout.target_class == params.target
  return jnp.min(jnp.where(mine, dist[slots], jnp.inf))


def optimal_steps(spec: SceneSpec, metres) -> np.ndarray:
  """Env steps of the shortest path counting moves only (metres / move distance; turns come on top)."""
  return np.ceil(np.asarray(metres) / spec.actions["move_distance"])
