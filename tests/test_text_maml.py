"""text-MAML's shared study: Algorithm 2 is SGD scored before each step and after the last; the summary's paired
verdicts follow the data; the table shows them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import tables
from jaxnav.algos import text_maml
from jaxnav.algos.text_maml import METHODS, Settings

SCENARIOS = ("a", "b")


def quadratic_pieces():
  """A toy task: the loss (θ − target)², its batch the target itself, the score −|θ − target|."""
  sample = lambda key, task, n: task.astype(jnp.float32)  # noqa: E731
  loss = lambda p, batch: (jnp.sum((p - batch) ** 2), {"success": -jnp.abs(p - batch).sum()})  # noqa: E731
  score = lambda p, key, task: {"success": -jnp.abs(p - task.astype(jnp.float32)).sum()}  # noqa: E731
  return loss, sample, score


def test_adaptation_is_sgd_scored_before_each_step_and_after_the_last():
  loss, sample, score = quadratic_pieces()
  tm = Settings(adapt_updates=3)
  task = jnp.asarray([2, 0], jnp.int32)
  curve = text_maml.adapt_and_score(tm, loss, sample, score, jax.random.key(0), jnp.zeros(2), 0.25, task)["success"]
  p, expected = np.zeros(2), []
  for _ in range(4):
    expected.append(-np.abs(p - [2, 0]).sum())
    p = p - 0.25 * 2 * (p - [2, 0])
  np.testing.assert_allclose(curve, expected, rtol=1e-6)  # -2, -1, -0.5, -0.25
  still = text_maml.adapt_and_score(tm, loss, sample, score, jax.random.key(0), jnp.zeros(2), 0.0, task)["success"]
  np.testing.assert_array_equal(still, [-2.0] * 4)  # α = 0 (no_adapt): the start scored four times


def synthetic_results(rng, seeds=4, tasks=5, updates=3):
  """maml well above no_adapt, the same as finetune, well below scratch (per seed and task)."""
  base = rng.uniform(0.2, 0.4, (seeds, tasks, updates + 1))
  values = {"no_adapt": base, "finetune": base + 0.3, "maml": base + 0.3, "scratch": base + 0.6}
  return {s: {m: {"success": v} for m, v in values.items()} for s in SCENARIOS}


def test_summary_verdicts_follow_the_data():
  results = synthetic_results(np.random.default_rng(0))
  summary = text_maml.summarise(results, SCENARIOS, ("success",), ("success",))
  verdicts = {row["claim"]: row["a"]["success"] for row in summary["claims"]}
  assert verdicts["maml > no_adapt"]["verdict"] == "holds"
  assert abs(verdicts["maml > no_adapt"]["diff"] - 0.3) < 1e-9
  assert verdicts["maml > finetune"]["verdict"] == "identical policies" and verdicts["maml > finetune"]["diff"] == 0
  assert verdicts["maml > scratch"]["verdict"] == "reversed"
  row = summary["maml"]["b"]
  r = results["b"]["maml"]["success"]
  assert row["success"] == pytest.approx(r[..., -1].mean()) and row["success_after_one_update"] == pytest.approx(
    r[..., 1].mean()
  )
  assert row["seeds"] == 4 and len(row["success_curve"]) == 4 and row["success_ci"] > 0
  text = tables.table(summary, SCENARIOS, {"success": "%"}, ("success",), "# toy")
  assert text.count("| maml > no_adapt |") == 2 and "reversed" in text and "holds" in text
  assert all(m in text.splitlines()[2] for m in METHODS)


def test_one_seed_intervals_come_from_tasks_and_say_so():
  results = synthetic_results(np.random.default_rng(1), seeds=1, tasks=6)
  summary = text_maml.summarise(results, SCENARIOS, ("success",), ("success",))
  claim = {row["claim"]: row["a"]["success"] for row in summary["claims"]}
  assert claim["maml > no_adapt"]["verdict"] == "holds (1 seed)"
  assert claim["maml > finetune"]["verdict"] == "identical policies"  # every paired difference is 0
  assert summary["maml"]["a"]["success_ci"] > 0  # over the 6 tasks


def test_the_adaptation_claim_is_after_minus_before_within_each_start():
  """Hand-made curves (3 seeds x 2 tasks x 3 scores): maml gains 0.2, 0.3 and 0.1 from its first score to its
  last, on the same episodes of its own start; finetune's curve is flat. The claim is after − before per seed, a
  Student t over the 3 seeds (t(2) = 4.303), not a difference between starts; wider than 5 points and holding 0,
  it is underpowered, with the seeds the spread needs."""
  gain = np.array([0.2, 0.3, 0.1])[:, None, None]  # (S, 1, 1)
  start = np.array([[0.1, 0.5], [0.0, 0.4], [0.3, 0.3]])[..., None]  # (S, tasks, 1): each seed's own start
  maml = np.concatenate([start, start + gain / 2, start + gain], -1)  # (S, tasks, U + 1)
  flat = np.repeat(start, 3, -1)
  results = {s: {m: {"success": flat} for m in METHODS} for s in SCENARIOS}
  for s in SCENARIOS:
    results[s]["maml"] = {"success": maml}
  summary = text_maml.summarise(results, SCENARIOS, ("success",), ("success",))
  rows = {row["claim"]: row["a"]["success"] for row in summary["adaptation"]}
  mine = rows["maml: after > before"]
  assert mine["diff"] == pytest.approx(0.2) and mine["ci"] == pytest.approx(4.302653 * 0.1 / np.sqrt(3), rel=1e-5)
  # ± 24.8 points holds 0 and is over the 5-point goal: at sd 0.1, t(17) · 0.1 / √18 = 0.0497 takes 18 seeds
  assert mine["verdict"] == "underpowered (needs 18 seeds)"
  assert rows["finetune: after > before"]["verdict"] == "identical policies"
  text = tables.table(summary, SCENARIOS, {"success": "%"}, ("success",), "# toy")
  assert "| maml: after > before | a | +20.0 ± 24.8 | underpowered (needs 18 seeds) |" in text


def test_algorithm_2_stops_where_its_validation_score_is_best():
  """Scored every 2 of 4 updates (3 points) with a validation score beside the test one: the curves have 3 points,
  the first the start's; `final` takes each (seed, task)'s test value at the first point of best validation
  success, not the last one nor the test's own best, and the claims use it."""
  loss, sample, score = quadratic_pieces()
  tm = Settings(adapt_updates=4, score_every=2)
  task = jnp.asarray([2, 0], jnp.int32)
  far = lambda p, key, task: {"success": -jnp.abs(p - 1.0).sum()}  # noqa: E731  best near θ = (1, 1)
  curve = text_maml.adapt_and_score(tm, loss, sample, score, jax.random.key(0), jnp.zeros(2), 0.25, task, far)
  p, expected = np.zeros(2), []
  for _ in range(5):
    expected.append(-np.abs(p - [2, 0]).sum())
    p = p - 0.25 * 2 * (p - [2, 0])
  np.testing.assert_allclose(curve["success"], expected[::2], rtol=1e-6)  # -2, -0.5, -0.125
  np.testing.assert_allclose(curve["validation_success"], [-2.0, -1.5, -1.875], rtol=1e-6)  # |θ − 1| at θ 0, 1.5, 1.875
  # hand-made: validation best at point 1 for task 0 (tied with point 2: the first), at point 0 for task 1
  test = np.array([[[0.1, 0.4, 0.9], [0.5, 0.2, 0.8]]])  # (S 1, tasks 2, P 3)
  validation = np.array([[[0.0, 0.6, 0.6], [0.7, 0.1, 0.3]]])
  stopped = text_maml.final({"success": test, "validation_success": validation}, "success")
  np.testing.assert_array_equal(stopped, [[0.4, 0.5]])
  np.testing.assert_array_equal(text_maml.final({"success": test}, "success"), [[0.9, 0.8]])
  # a field with episodes after the points (S, tasks, P, E), read at the stop either way
  actions = np.arange(1 * 2 * 3 * 4).reshape(1, 2, 3, 4)
  for kept, stop in (({"validation_success": validation}, [1, 0]), ({}, [2, 2])):
    read = text_maml.final({"actions": actions, "success": test, **kept}, "actions")
    np.testing.assert_array_equal(read, [[actions[0, 0, stop[0]], actions[0, 1, stop[1]]]])
  results = {s: {m: {"success": test, "validation_success": validation} for m in METHODS} for s in SCENARIOS}
  summary = text_maml.summarise(results, SCENARIOS, ("success",), ("success",))
  assert summary["maml"]["a"]["success"] == pytest.approx(0.45) and summary["maml"]["a"]["stop_point"] == 0.5
  effect = {row["claim"]: row["a"]["success"] for row in summary["adaptation"]}["maml: after > before"]
  assert effect["diff"] == pytest.approx((0.4 - 0.1 + 0.5 - 0.5) / 2)


def test_scoring_every_few_updates_keeps_each_updates_episodes():
  """With episodes that depend on their key, Algorithm 2 scored every 2 updates walks the same path as scored
  after each: its curve is every other point of the other's."""
  loss, _, score = quadratic_pieces()
  noisy = lambda key, task, n: task.astype(jnp.float32) + jax.random.normal(key, (2,))  # noqa: E731
  task = jnp.asarray([2, 0], jnp.int32)
  run = lambda every: text_maml.adapt_and_score(  # noqa: E731
    Settings(adapt_updates=4, score_every=every), loss, noisy, score, jax.random.key(3), jnp.zeros(2), 0.25, task
  )["success"]
  np.testing.assert_allclose(run(2), run(1)[::2], rtol=1e-6)
  assert text_maml.settings_error(Settings(adapt_updates=4, score_every=3)) == (
    "--score-every 3 does not divide --adapt-updates 4"
  )
