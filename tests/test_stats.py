"""jaxnav.stats: Student t for any number of seeds, the seeds a half-width needs, verdicts and the pilot gate."""

import numpy as np
import pytest
from scipy import stats as scipy_stats

from jaxnav import stats


@pytest.mark.parametrize("seeds", [2, 10, 30])
def test_t_quantiles_are_scipys(seeds):
  assert stats.t975(seeds - 1) == pytest.approx(scipy_stats.t.ppf(0.975, seeds - 1), rel=1e-12)
  rng = np.random.default_rng(seeds)
  values = rng.random((seeds, 5))
  mean, half = stats.mean_ci(values)
  per_seed = values.mean(1)
  low, high = scipy_stats.t.interval(0.95, seeds - 1, loc=per_seed.mean(), scale=scipy_stats.sem(per_seed))
  assert mean == pytest.approx(per_seed.mean()) and half == pytest.approx((high - low) / 2, rel=1e-9)


def test_more_than_ten_seeds_get_t_not_the_normal_quantile():
  """At 11 seeds (10 degrees of freedom) the interval uses t = 2.23, not 1.96."""
  values = np.arange(11.0)[:, None]
  _, half = stats.mean_ci(values)
  assert half == pytest.approx(2.228 * values.std(ddof=1) / np.sqrt(11), rel=1e-3)


def test_seeds_for_a_half_width_follow_the_t_arithmetic():
  """sd 5 points over seeds, a ± 6 goal: t(n − 1)·5/√n first drops under 6 at n = 6 (2.57·5/√6 = 5.25; n = 5
  gives 2.78·5/√5 = 6.21)."""
  assert stats.seeds_for(0.05, 0.06) == 6
  # measured: ± 10 points over 4 seeds is sd 10·2/3.18 = 6.28 points -> 7 seeds for ± 6 (2.45·6.28/√7 = 5.81;
  # 6 seeds give 2.57·6.28/√6 = 6.60)
  assert stats.seeds_needed(0.10, 4, 0.06) == 7 and stats.seeds_needed(0.1, 1, 0.06) is None


def test_verdicts_say_underpowered_where_the_interval_is_wider_than_the_goal():
  assert stats.verdict(0.10, 0.05, 8, goal=0.06) == "holds"
  assert stats.verdict(-0.10, 0.05, 8, goal=0.06) == "reversed"
  assert stats.verdict(0.01, 0.05, 8, goal=0.06) == "within noise"
  assert stats.verdict(0.01, 0.10, 4, goal=0.06) == "underpowered (needs 7 seeds)"
  assert stats.verdict(0.01, 0.10, 4) == "within noise"  # no goal: not a primary test


def test_the_gate_refuses_a_lower_bound_under_it():
  """35 ± 10 % against a 30 % gate: the point estimate clears it, the lower bound (25 %) does not."""
  assert not stats.gate(0.35, 0.10, 0.30)
  assert stats.gate(0.45, 0.10, 0.30) and stats.gate(0.40, 0.10, 0.30)
  assert not stats.gate(0.9, None, 0.30)  # no interval, no pass
