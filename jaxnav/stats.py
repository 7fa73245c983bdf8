"""Confidence half-widths of the studies' means and paired differences (95 %), and the verdicts they give."""

import numpy as np

T_975 = {1: 12.71, 2: 4.30, 3: 3.18, 4: 2.78, 5: 2.57, 6: 2.45, 7: 2.36, 8: 2.31, 9: 2.26}  # Student t, 95 %


def mean_ci(values: np.ndarray):
  """(mean, 95 % half-width) of (S, E) values: over the seeds' means (Student t) when S > 1, else over episodes."""
  values = np.asarray(values, float)
  if values.shape[0] > 1:
    per_seed = values.mean(1)
    s = per_seed.size
    return float(per_seed.mean()), float(T_975.get(s - 1, 1.96) * per_seed.std(ddof=1) / np.sqrt(s))
  flat = values.ravel()
  if flat.size < 2:
    return float(flat.mean()) if flat.size else float("nan"), None
  return float(flat.mean()), float(1.96 * flat.std(ddof=1) / np.sqrt(flat.size))


def paired(better: np.ndarray, worse: np.ndarray) -> tuple[float, float | None]:
  """(mean, 95 % half-width) of better − worse, paired on the same (S, E) episodes: over the seeds' mean
  differences (Student t) when S > 1, else over episodes."""
  return mean_ci(np.asarray(better, float) - np.asarray(worse, float))


def verdict(mean: float, half: float | None, seeds: int, identical: bool = False) -> str:
  """identical policies where every paired episode came out the same; else holds / reversed where the interval
  excludes 0, else within noise; one seed's interval (over episodes) leaves out the spread between training seeds,
  and says so."""
  if identical:
    return "identical policies"
  if half is None:
    return "within noise"
  word = "holds" if mean - half > 0 else "reversed" if mean + half < 0 else "within noise"
  return word if seeds > 1 else f"{word} (1 seed)"
