"""Scoring guided episodes by horizon, door bin and distance, and one policy paired against another: means and 95 %
half-widths over every (seed, episode) pair, the bins weighted by their share of all houses for the overall figure."""

import numpy as np

from jaxnav.stats import verdict


def pooled(x: np.ndarray, which: np.ndarray, share: np.ndarray) -> dict:
  """Of (S, E) per-episode values: {mean, ci} overall (bin means weighted by `share`; variance Σ w² var / n) and
  {mean, ci, episodes} per bin, each over the bin's S × n (seed, episode) pairs (normal, 1.96). The seeds play the
  same episodes, and their spread enters only through the pairs' variance: `paired` also gives each seed's
  difference, to read beside it."""
  bins = []
  for b in range(len(share)):
    v = np.asarray(x, float)[:, which == b].ravel()
    ci = 1.96 * v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else None
    bins.append({"mean": float(v.mean()) if v.size else None, "ci": ci, "episodes": int(v.size)})
  full = [(w, b) for w, b in zip(share, bins) if b["episodes"] and w > 0]  # empty bins: the weights renormalised
  total = sum(w for w, _ in full)
  mean = sum(w * b["mean"] for w, b in full) / total
  known = all(b["ci"] is not None for _, b in full)
  var = sum((w / total) ** 2 * (b["ci"] / 1.96) ** 2 for w, b in full) if known else None
  return {"mean": float(mean), "ci": float(1.96 * np.sqrt(var)) if known else None, "bins": bins}


def score(outcomes, horizons, which, share, metres: np.ndarray, metre_edges) -> dict:
  """Of (S, E) outcomes: {f"H{h}": {success, success_ci, by_doors: [{mean, ci, episodes}]}}, the success by metres
  from the spawn to the target room at every H ({"by_distance": {f"H{h}": [...]}, "bin_episodes"}) and the mean
  sub-tasks proposed (weighted as success)."""
  reached = np.asarray(outcomes.steps)  # (S, E)
  edges = np.asarray(metre_edges, float)
  metre_bin = np.clip(np.digitize(metres, edges) - 1, 0, len(edges) - 2)
  out, table = {}, {}
  for h in horizons:
    ok = reached <= h
    p = pooled(ok, which, share)
    out[f"H{h}"] = {"success": p["mean"], "success_ci": p["ci"], "by_doors": p["bins"]}
    table[f"H{h}"] = [
      float(ok[:, metre_bin == b].mean()) if (metre_bin == b).any() else None for b in range(len(edges) - 1)
    ]
  out["by_distance"] = table
  out["bin_episodes"] = [int((metre_bin == b).sum()) for b in range(len(edges) - 1)]
  out["decisions"] = pooled(np.asarray(outcomes.decisions), which, share)["mean"]
  return out


def paired(a, b, h: int, which, share) -> dict:
  """a − b success at horizon h on the same (seed, episode) pairs: {diff, ci, verdict} overall and per door bin
  ("identical policies" where every pair came out the same, "identical outcomes" within a bin), and each seed's
  overall difference."""
  sa, sb = np.asarray(a.steps) <= h, np.asarray(b.steps) <= h
  d = sa.astype(float) - sb
  seeds = d.shape[0]
  p = pooled(d, which, share)
  one = lambda mean, ci, same: {"diff": mean, "ci": ci, "verdict": verdict(mean, ci, seeds, same)}  # noqa: E731
  same = lambda k: bool((sa[:, which == k] == sb[:, which == k]).all())  # noqa: E731
  bins = [one(q["mean"], q["ci"], same(k)) if q["episodes"] else None for k, q in enumerate(p["bins"])]
  for r in bins:  # within one bin, the same outcome on every pair says no more than that
    if r is not None and r["verdict"] == "identical policies":
      r["verdict"] = "identical outcomes"
  per_seed = [pooled(d[s : s + 1], which, share)["mean"] for s in range(seeds)]
  return {**one(p["mean"], p["ci"], bool((sa == sb).all())), "by_doors": bins, "per_seed": per_seed}
