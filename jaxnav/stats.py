"""Confidence half-widths of the studies' means and paired differences (95 %), the verdicts they give, the seeds a
claim needs and the gates a pilot passes."""

import numpy as np
from scipy import stats as scipy_stats


def t975(df: int) -> float:
  """Student t's 97.5 % quantile at `df` degrees of freedom (a two-sided 95 % interval)."""
  return float(scipy_stats.t.ppf(0.975, df))


def mean_ci(values: np.ndarray):
  """(mean, 95 % half-width) of (S, E) values: over the seeds' means (Student t) when S > 1, else over episodes."""
  values = np.asarray(values, float)
  if values.shape[0] > 1:
    per_seed = values.mean(1)
    s = per_seed.size
    return float(per_seed.mean()), float(t975(s - 1) * per_seed.std(ddof=1) / np.sqrt(s))
  flat = values.ravel()
  if flat.size < 2:
    return float(flat.mean()) if flat.size else float("nan"), None
  return float(flat.mean()), float(1.96 * flat.std(ddof=1) / np.sqrt(flat.size))


def paired(better: np.ndarray, worse: np.ndarray) -> tuple[float, float | None]:
  """(mean, 95 % half-width) of better − worse, paired on the same (S, E) episodes: over the seeds' mean
  differences (Student t) when S > 1, else over episodes."""
  return mean_ci(np.asarray(better, float) - np.asarray(worse, float))


def seeds_for(sd: float, half: float, most: int = 10_000) -> int:
  """The fewest seeds (≥ 2) whose 95 % Student-t half-width t(n − 1)·sd/√n is at most `half`, for a spread `sd`
  over seeds (`most` if even that many do not reach it)."""
  n = 2
  while n < most and t975(n - 1) * sd / np.sqrt(n) > half:
    n += 1
  return n


def seeds_needed(half: float | None, seeds: int, goal: float) -> int | None:
  """Seeds that would bring a 95 % half-width measured with `seeds` seeds to `goal` at the spread it showed (None
  with one seed, whose interval is over episodes)."""
  if seeds < 2 or half is None:
    return None
  return seeds_for(half * np.sqrt(seeds) / t975(seeds - 1), goal)


def verdict(mean: float, half: float | None, seeds: int, identical: bool = False, goal: float | None = None) -> str:
  """identical policies where every paired episode came out the same; else holds / reversed where the interval
  excludes 0; else within noise, or underpowered (with the seeds it would need) where the half-width is over the
  pre-registered `goal`. One seed's interval (over episodes) leaves out the spread between training seeds, and
  says so."""
  if identical:
    return "identical policies"
  if half is None:
    return "within noise"
  word = "holds" if mean - half > 0 else "reversed" if mean + half < 0 else "within noise"
  if word == "within noise" and goal is not None and seeds > 1 and half > goal:
    word = f"underpowered (needs {seeds_needed(half, seeds, goal)} seeds)"
  return word if seeds > 1 else f"{word} (1 seed)"


def gate(mean: float, half: float | None, threshold: float) -> bool:
  """A pilot passes its gate only if the 95 % lower bound of its score clears the threshold (a point estimate
  over the gate with an interval reaching under it does not pass)."""
  return half is not None and mean - half >= threshold
