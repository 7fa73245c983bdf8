"""The roomnav study's pure parts: its splits, the sub-policy's training tasks, the learned prior beside the spec's
hidden one, ψ_y's local search, and scoring guided episodes by horizon and distance."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.algos import on_policy
from jaxnav.envs.roomnav import RoomNav, room_distance
from jaxnav.nn import actor_critic
from jaxnav.spec import with_horizon
from jaxnav.splits import layout_keys
from jaxnav.stats import mean_ci
from jaxnav.tasks.roomnav import brm
from jaxnav.tasks.roomnav.config import RoomNavConfig
from jaxnav.wrappers.episode import EpisodeStats


def make_env(cfg: RoomNavConfig, spec, horizon: int) -> RoomNav:
  return RoomNav(with_horizon(spec, horizon), spec.ruleset("keys"))


def split_tasks(env: RoomNav, first: int, n: int):
  """(n,) RoomNav tasks of layout seeds first .. first + n − 1 (house and target room both drawn from the seed)."""
  return jax.vmap(env.sample_params)(layout_keys(first, n))


def subpolicy_net(cfg: RoomNavConfig, env: RoomNav):
  """The target-room-conditioned sub-policy: the plain actor-critic over room-type targets."""
  return actor_critic.from_config(cfg.network, env.spec, env.num_actions, "plain", env.target_names)


def make_trainer(cfg: RoomNavConfig, env: RoomNav) -> on_policy.Trainer:
  """The sub-policy's on-policy trainer; SPL's optimal path is the metres from the spawn to the target room."""
  stats = EpisodeStats(env, lambda p: room_distance(env.spec, p.layout, p.target, p.layout.spawn[:2]))
  return on_policy.make_trainer(
    stats, subpolicy_net(cfg, env), cfg.learning, cfg.algo, cfg.envs, cfg.rollout, cfg.seeds
  )


def training_tasks(trainer: on_policy.Trainer, cfg: RoomNavConfig) -> on_policy.Tasks:
  """The sub-policy's auto-reset pool: layout seeds 0 .. pool − 1 (its states hold each task's metres to the target
  room)."""
  return trainer.tasks(split_tasks(trainer.env, 0, cfg.pool))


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


def score(outcomes, horizons, metres: np.ndarray, bins) -> dict:
  """{f"H{h}": {success, success_ci}} of (S, E) outcomes, and the success-vs-distance table per H:
  {"by_distance": {f"H{h}": [success per bin]}, "bin_episodes": [...]}."""
  reached = np.asarray(outcomes.steps)  # (S, E)
  out = {}
  edges = np.asarray(bins, float)
  which = np.clip(np.digitize(metres, edges) - 1, 0, len(edges) - 2)  # (E,) bin of each episode
  table = {}
  for h in horizons:
    ok = reached <= h
    out[f"H{h}"] = dict(zip(("success", "success_ci"), mean_ci(ok)))
    table[f"H{h}"] = [float(ok[:, which == b].mean()) if (which == b).any() else None for b in range(len(edges) - 1)]
  out["by_distance"] = table
  out["bin_episodes"] = [int((which == b).sum()) for b in range(len(edges) - 1)]
  out["decisions"] = float(np.mean(outcomes.decisions))
  return out


def paired(a, b, h: int) -> dict:
  """a − b success at horizon h over the same episodes: mean and 95 % half-width over seeds (episodes if one)."""
  d = (np.asarray(a.steps) <= h).astype(float) - (np.asarray(b.steps) <= h)
  mean, ci = mean_ci(d)
  verdict = "within noise" if ci is None or abs(mean) <= ci else ("holds" if mean > 0 else "reversed")
  return {"diff": mean, "ci": ci, "verdict": verdict}
