"""The embodied splits (as distil-adapt's and SAVN's): training houses with trained targets, unseen houses, and held-out
target classes in unseen houses, plus a validation split of its own unseen houses; evaluation tasks that need a
search; each episode's distance to its nearest success viewpoint (SPL's anchor).

A house is named by its layout seed: task `s` of a split is `ObjectNav.sample_params(fold_in(ROOT, s), targets)`,
the house and the target class both drawn from that key; a split that needs a search keeps the first seeds whose
task qualifies. Training uses seeds [0, pool); the unseen test splits
start at `unseen_seed` and the validation split at `validation_seed`, so no two of them share a house.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.config import option
from jaxnav.envs.objnav import EnvParams, ObjectNav
from jaxnav.geodesic import success_distance
from jaxnav.spec import SceneSpec, SpecError

SPLITS = ("seen_scenes", "unseen_scenes", "unseen_targets")  # the test splits
VALIDATION = "validation"  # unseen houses of their own, trained targets: every choice of model or setting is made here
EVAL_SPLITS = SPLITS + (VALIDATION,)
HELD_OUT_TARGETS = ("spoon", "juice", "socks", "keys")  # the default unseen target classes (the keys paper's four)
ROOT = 2019  # the root key of every layout seed


@dataclasses.dataclass(frozen=True)
class Houses:
  """The layout seeds of a study's splits in the procedural houses (objnav's, roomnav's): training houses
  0 .. pool − 1, validation houses from `validation_seed`, test houses from `unseen_seed`; each task's checks say
  how far its splits reach, so that no two share a house."""

  # a pool of 1,024 objnav tasks is learnt by heart, more generalise (eval/objnav/README.md, the default run)
  pool: int = option(8192, "training houses (layout seeds 0 .. pool − 1)", min=1)
  validation_seed: int = option(
    500_000, "first layout seed of the validation houses (houses of neither the pool nor the test splits)", min=1
  )
  unseen_seed: int = option(1_000_000, "first layout seed of the unseen test houses (must exceed pool)", min=1)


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
  return seed_keys(first + jnp.arange(n))


def seed_keys(seeds) -> jax.Array:
  """(n,) keys of the layout seeds `seeds` (n,)."""
  return jax.vmap(lambda s: jax.random.fold_in(jax.random.key(ROOT), s))(jnp.asarray(seeds, jnp.int32))


def training_params(env: ObjectNav, unseen: np.ndarray, n: int) -> EnvParams:
  """The first n training tasks (layout seeds 0 .. n − 1, targets not `unseen` ((T,) bool)): EnvParams (n, ...)."""
  return jax.vmap(lambda k: env.sample_params(k, ~unseen))(layout_keys(0, n))


def split_seeds(split: str, unseen: np.ndarray, unseen_seed: int, validation_seed: int) -> tuple[int, np.ndarray]:
  """(first layout seed, allowed targets (T,) bool) of a split: seen_scenes are the training tasks (seeds 0 ..,
  trained targets), unseen_scenes the unseen seeds with trained targets, unseen_targets the same seeds with held-out
  ones, validation the seeds from `validation_seed` with trained targets."""
  first = {"seen_scenes": 0, VALIDATION: validation_seed}.get(split, unseen_seed)
  return first, np.asarray(unseen if split == "unseen_targets" else ~unseen)


def seeded_tasks(env: ObjectNav, first, n: int, allowed) -> EnvParams:
  """(n,) tasks of layout seeds first .. first + n − 1, targets among `allowed` (T,); `first` and `allowed` may be
  traced, so that one compiled program draws every split."""
  return jax.vmap(lambda k: env.sample_params(k, jnp.asarray(allowed)))(layout_keys(first, n))


def task_distance(env: ObjectNav, params: EnvParams):
  """(moves to the nearest success viewpoint from the spawn (), target in view at the spawn ()) of one task."""
  moves = jnp.ceil(success_distance(env.spec, params, params.layout.spawn[:2]) / env.spec.actions["move_distance"])
  _, state = env.reset(jax.random.key(0), params)
  return moves, state.visible


def navigable_tasks(env: ObjectNav, first, n: int, allowed, min_moves: int, tries: int = 8):
  """(n,) tasks that need a search: the first n layout seeds from `first` on, among n × `tries` of them, whose task
  (seeded_tasks') has its nearest success viewpoint at least `min_moves` moves away and its target out of view at
  the spawn; and (n,) bool whether each qualified (where fewer than n do, the rest are the first that did not)."""
  drawn = seeded_tasks(env, first, n * tries, allowed)
  order, ok = navigable_order(env, drawn, n, min_moves)
  return jax.tree_util.tree_map(lambda x: x[order], drawn), ok


def navigable_order(env: ObjectNav, drawn: EnvParams, n: int, min_moves: int):
  """((n,) indices into the tasks `drawn`, (n,) bool whether each needs a search): the first n that do (at least
  `min_moves` moves to success, the target out of view at the spawn), then the first that do not."""
  moves, visible = jax.vmap(lambda p: task_distance(env, p))(drawn)
  ok = (moves >= min_moves) & ~visible
  order = jnp.argsort(~ok, stable=True)[:n]  # the qualifying seeds first, each group in seed order
  return order, ok[order]


def split_tasks(env: ObjectNav, split: str, n: int, unseen: np.ndarray, unseen_seed: int, validation_seed: int):
  """(n,) tasks of a split, unfiltered (see split_seeds): EnvParams (n, ...)."""
  first, allowed = split_seeds(split, unseen, unseen_seed, validation_seed)
  return seeded_tasks(env, first, n, allowed)


def optimal_steps(spec: SceneSpec, metres) -> np.ndarray:
  """Env steps of the shortest path counting moves only (metres / move distance; turns come on top)."""
  return np.ceil(np.asarray(metres) / spec.actions["move_distance"])
