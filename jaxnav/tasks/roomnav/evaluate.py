"""Scoring guided episodes by horizon, door bin and distance, and one policy paired against another: means and 95 %
half-widths over the training seeds (Student t over each seed's mean; one seed: over its episodes), the bins
weighted by their share of all houses for the overall figure."""

import numpy as np

from jaxnav.stats import t975, verdict


def weighted(bin_means: np.ndarray, share: np.ndarray) -> np.ndarray:
  """(..., K) bin means -> (...) their mean weighted by `share`, over the bins that hold episodes (NaN: empty; the
  weights renormalised over the rest)."""
  w = np.where(np.isnan(bin_means), 0.0, np.asarray(share, float))
  return np.nansum(bin_means * w, -1) / w.sum(-1)


def over_seeds(per_seed: np.ndarray) -> tuple[float, float]:
  """(mean, Student-t 95 % half-width) of S ≥ 2 seeds' values."""
  s = per_seed.size
  return float(per_seed.mean()), float(t975(s - 1) * per_seed.std(ddof=1) / np.sqrt(s))


def pooled(x: np.ndarray, which: np.ndarray, share: np.ndarray) -> dict:
  """Of (S, E) per-episode values (every seed plays the same E episodes): {mean, ci, per_seed} overall (each seed's
  bin means weighted by `share`) and {mean, ci, episodes, per_seed} per door bin. With S ≥ 2 seeds every interval
  is a Student t over the S seeds' own means, so the spread between training seeds is the spread it reports; one
  seed's is over its episodes (normal, 1.96; overall variance Σ w² var / n), which leaves that spread out."""
  x = np.asarray(x, float)
  seeds, k = x.shape[0], len(share)
  means = np.full((seeds, k), np.nan)  # (S, K) each seed's mean per bin
  for b in range(k):
    if (which == b).any():
      means[:, b] = x[:, which == b].mean(1)
  overall = weighted(means, share)  # (S,)
  bins = []
  for b in range(k):
    n = int((which == b).sum()) * seeds
    if not n:
      bins.append({"mean": None, "ci": None, "episodes": 0, "per_seed": None})
      continue
    v = x[:, which == b]
    mean, ci = over_seeds(means[:, b]) if seeds > 1 else (float(v.mean()), None)
    if seeds == 1 and v.size > 1:
      ci = float(1.96 * v.std(ddof=1) / np.sqrt(v.size))
    bins.append({"mean": mean, "ci": ci, "episodes": n, "per_seed": means[:, b].tolist()})
  if seeds > 1:
    mean, ci = over_seeds(overall)
  else:
    full = [(w, q) for w, q in zip(share, bins) if q["episodes"] and w > 0]
    total = sum(w for w, _ in full)
    known = all(q["ci"] is not None for _, q in full)
    var = sum((w / total) ** 2 * (q["ci"] / 1.96) ** 2 for w, q in full) if known else None
    mean, ci = float(overall[0]), float(1.96 * np.sqrt(var)) if known else None
  return {"mean": mean, "ci": ci, "per_seed": overall.tolist(), "bins": bins}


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
    out[f"H{h}"] = {"success": p["mean"], "success_ci": p["ci"], "per_seed": p["per_seed"], "by_doors": p["bins"]}
    table[f"H{h}"] = [
      float(ok[:, metre_bin == b].mean()) if (metre_bin == b).any() else None for b in range(len(edges) - 1)
    ]
  out["by_distance"] = table
  out["bin_episodes"] = [int((metre_bin == b).sum()) for b in range(len(edges) - 1)]
  out["decisions"] = pooled(np.asarray(outcomes.decisions), which, share)["mean"]
  return out


GOAL = (
  0.05  # a claim's 95 % half-width goal: wider and holding 0, the verdict is underpowered (with the seeds it needs)
)


def paired(a, b, h: int, which, share) -> dict:
  """a − b success at horizon h on the same (seed, episode) pairs: {diff, ci, verdict} overall and per door bin
  ("identical policies" where every pair came out the same, "identical outcomes" within a bin), each an interval
  over the seeds' own differences, and each seed's difference (overall and per bin)."""
  sa, sb = np.asarray(a.steps) <= h, np.asarray(b.steps) <= h
  d = sa.astype(float) - sb
  seeds = d.shape[0]
  p = pooled(d, which, share)
  one = lambda mean, ci, same: {"diff": mean, "ci": ci, "verdict": verdict(mean, ci, seeds, same, GOAL)}  # noqa: E731
  same = lambda k: bool((sa[:, which == k] == sb[:, which == k]).all())  # noqa: E731
  bins = [
    {**one(q["mean"], q["ci"], same(k)), "per_seed": q["per_seed"]} if q["episodes"] else None
    for k, q in enumerate(p["bins"])
  ]
  for r in bins:  # within one bin, the same outcome on every pair says no more than that
    if r is not None and r["verdict"] == "identical policies":
      r["verdict"] = "identical outcomes"
  return {**one(p["mean"], p["ci"], bool((sa == sb).all())), "by_doors": bins, "per_seed": p["per_seed"]}
