"""Timing for the benchmarks: rates as medians over repeats (the machines here are shared and noisy)."""

import statistics
import time


def median_rate(fn, work: float, repeats: int) -> tuple[float, list[float]]:
  """Runs fn() `repeats` times; returns the median of work/seconds and every rate."""
  rates = []
  for _ in range(repeats):
    t = time.perf_counter()
    fn()
    rates.append(work / (time.perf_counter() - t))
  return statistics.median(rates), rates


def interleaved_rates(timed, repeats: int) -> dict:
  """{name: [rate per round]} of `timed` [(name, call, work)], every call timed in turn in each of `repeats`
  rounds, so that the host's drift hits all of them alike."""
  rates = {name: [] for name, _, _ in timed}
  for _ in range(repeats):
    for name, call, work in timed:
      t = time.perf_counter()
      call()
      rates[name].append(work / (time.perf_counter() - t))
  return rates


def median_ratio(ours: list, theirs: list) -> float:
  """The median of the rounds' own ratios."""
  return statistics.median(a / b for a, b in zip(ours, theirs))
