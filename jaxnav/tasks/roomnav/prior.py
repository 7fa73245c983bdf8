"""BRM's prior learnt from training houses beside the spec's hidden one, and ψ_y's local search."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.tasks.roomnav import brm
from jaxnav.tasks.roomnav.config import RoomNavConfig


def learn_prior(cfg: RoomNavConfig, spec, layouts, key) -> brm.Model:
  """ψ_z from the first `prior_houses` training houses, by the configured estimate; ψ_y at its start values."""
  first = jax.tree_util.tree_map(lambda x: x[: cfg.prior_houses], layouts)
  if cfg.prior == "explore":
    return brm.exploration_prior(spec, first, key, cfg.explore_trials, cfg.explore_moves, cfg.psi0, cfg.psi1)
  return brm.mle_prior(spec, first, cfg.psi0, cfg.psi1)


def prior_agreement(spec, rooms: np.ndarray) -> dict:
  """Spearman's rank correlation between the learned P(z_ij) and the spec's hidden affinity over the pairs of
  distinct types (a type with itself is never a step of a plan), with each type's most and least likely
  neighbours under both."""
  from scipy.stats import spearmanr  # here, not at import: `import jaxnav.tasks` stays light

  K = spec.num_rooms
  iu = np.triu_indices(K, 1)
  rho = float(spearmanr(rooms[iu], spec.room_affinity[iu])[0])
  out = {"spearman": rho, "pairs": len(iu[0]), "neighbours": {}}
  for i, name in enumerate(spec.room_names):
    others = [j for j in range(K) if j != i]
    by = lambda m: sorted(others, key=lambda j: -m[i, j])  # noqa: E731
    out["neighbours"][name] = {
      "learned_most": spec.room_names[by(rooms)[0]],
      "learned_least": spec.room_names[by(rooms)[-1]],
      "hidden_most": spec.room_names[by(spec.room_affinity)[0]],
      "hidden_least": spec.room_names[by(spec.room_affinity)[-1]],
    }
  return out


def psi_candidates(psi0: float, psi1: float) -> np.ndarray:
  """(5, 2) the local search's star around (ψ0, ψ1): itself, ψ0 × or ÷ 3, ψ1 × or ÷ 2 (kept below 1)."""
  return np.array([[psi0, psi1], [psi0 * 3, psi1], [psi0 / 3, psi1], [psi0, min(psi1 * 2, 0.9)], [psi0, psi1 / 2]])


def with_psi(model: brm.Model, psi) -> brm.Model:
  return model._replace(psi0=jnp.asarray(psi[..., 0], jnp.float32), psi1=jnp.asarray(psi[..., 1], jnp.float32))
