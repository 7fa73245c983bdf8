"""Scoring guided episodes by horizon and distance, and BRM paired against another policy."""

import numpy as np

from jaxnav.stats import mean_ci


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
