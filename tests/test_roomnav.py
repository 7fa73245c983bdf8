"""RoomNav and BRM: the posterior and planner against hand-computed cases, the prior against the spec's hidden one, the
env's targets and reward, the graph level against the numpy peer, and the CLI end to end."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.bench import numpy_brm
from jaxnav.envs.roomnav import RoomNav, room_distance
from jaxnav.layout import make_grid
from jaxnav.tasks.roomnav import brm, guided, roadmap
from jaxnav.tasks.roomnav import prior as room_prior
from jaxnav.tasks.roomnav import trainer as room_trainer
from jaxnav.tasks.roomnav.config import RoomNavConfig
from jaxnav.train import main as train_main

PSI0, PSI1 = 0.001, 0.15


@pytest.fixture(scope="module")
def spec():
  return jaxnav.default_spec()


@pytest.fixture(scope="module")
def houses(spec):
  """200 RoomNav tasks of training layout seeds (BRM's 200 training houses) and 64 of test seeds."""
  env = RoomNav(spec)
  return (
    jax.jit(lambda: room_trainer.split_tasks(env, 0, 200))(),
    jax.jit(lambda: room_trainer.split_tasks(env, 10**6, 64))(),
  )


def model_of(rooms, psi0=PSI0, psi1=PSI1):
  rooms = np.asarray(rooms, np.float32)
  return brm.Model(jnp.asarray(rooms), jnp.zeros((len(rooms), 1)), jnp.float32(psi0), jnp.float32(psi1))


def test_observe_counts_pairs_both_seen_as_positive_and_one_seen_as_negative():
  c = brm.observe(brm.no_counts(3), jnp.array([True, True, False]))
  np.testing.assert_array_equal(c.pos, [[0, 1, 0], [1, 0, 0], [0, 0, 0]])
  np.testing.assert_array_equal(c.neg, [[0, 0, 1], [0, 0, 1], [1, 1, 0]])
  c = brm.observe(c, jnp.array([True, True, False]))
  assert float(c.pos[0, 1]) == 2 and float(c.neg[1, 2]) == 2


def test_posterior_matches_bayes_rule_by_hand():
  prior = np.full((3, 3), 0.5)
  prior[0, 2] = prior[2, 0] = 0.2
  m = model_of(prior)
  counts = brm.Counts(
    jnp.array([[0, 1, 0], [1, 0, 2], [0, 2, 0]], jnp.float32), jnp.array([[0, 0, 1], [0, 0, 1], [1, 1, 0]], jnp.float32)
  )
  post = np.exp(np.asarray(brm.log_posterior(m, counts)))
  # (0,1): one positive, prior .5: (1 − ψ1) / ((1 − ψ1) + ψ0)
  assert post[0, 1] == pytest.approx(0.85 / (0.85 + 0.001), rel=1e-5)
  # (0,2): one negative, prior .2: .2 ψ1 / (.2 ψ1 + .8 (1 − ψ0))
  assert post[0, 2] == pytest.approx(0.2 * 0.15 / (0.2 * 0.15 + 0.8 * 0.999), rel=1e-5)
  # (1,2): two positives and one negative: W1 = .5 · .15 · .85², W0 = .5 · .999 · .001²
  w1, w0 = 0.5 * 0.15 * 0.85**2, 0.5 * 0.999 * 0.001**2
  assert post[1, 2] == pytest.approx(min(w1 / (w1 + w0), 1 - brm.EPS), rel=1e-5)
  # no observation: the prior
  assert post[0, 0] == pytest.approx(0.5, rel=1e-5)


def test_planner_takes_the_most_likely_path_by_hand():
  p = np.full((4, 4), 1e-4)
  for (i, j), v in {(0, 1): 0.9, (1, 3): 0.9, (0, 3): 0.5, (0, 2): 0.8, (2, 3): 0.7}.items():
    p[i, j] = p[j, i] = v
  log_p = jnp.log(jnp.asarray(p, jnp.float32))
  here = lambda *t: jnp.isin(jnp.arange(4), jnp.array(t))  # noqa: E731
  sub, logp = brm.plan(log_p, here(0), 3)  # 0-1-3: .81 beats 0-3: .5 and 0-2-3: .56
  assert int(sub) == 1 and float(logp) == pytest.approx(np.log(0.81), rel=1e-5)
  p[0, 3] = p[3, 0] = 0.85  # now the direct edge wins
  sub, _ = brm.plan(jnp.log(jnp.asarray(p, jnp.float32)), here(0), 3)
  assert int(sub) == 3
  assert int(brm.plan(log_p, here(3), 3)[0]) == 3  # inside the goal: the goal
  assert int(brm.plan(log_p, here(0, 2), 3)[0]) in (1, 3)  # from either current type, never a current one
  np.testing.assert_allclose(brm.path_costs(log_p, 3), -np.log([0.81, 0.9, 0.7, 1.0]), rtol=1e-5)
  # the numpy peer plans the same
  assert numpy_brm.plan(np.asarray(log_p), 0, 3) == 1


def test_object_goal_picks_the_room_most_likely_reached_and_holding_it():
  p = np.full((3, 3), 1e-4)
  p[0, 1] = p[1, 0] = 0.9
  p[0, 2] = p[2, 0] = 0.3
  objects = jnp.array([[0.1], [0.5], [0.9]])  # P(room type holds the object)
  # reach·hold: type 1: .9 · .5 = .45, type 2: .3 · .9 = .27, type 0 (here): 1 · .1
  assert int(brm.object_room(jnp.log(jnp.asarray(p, jnp.float32)), objects, jnp.array([True, False, False]), 0)) == 1


def test_mle_prior_counts_doors_between_types_where_both_occur(spec, houses):
  train, _ = houses
  L = jax.tree_util.tree_map(np.asarray, train.layout)
  K, grid = spec.num_rooms, make_grid(spec)
  pos, cnt = np.zeros((K, K)), np.zeros((K, K))
  for h in range(len(L.room_type)):
    types = L.room_type[h]
    count = np.bincount(types[types >= 0], minlength=K)
    joined = np.zeros((K, K), bool)
    for e in np.flatnonzero(L.door[h]):
      a, b = types[grid.edge_cells[e]]
      joined[a, b] = joined[b, a] = True
    both = np.outer(count > 0, count > 0) & ~(np.eye(K, dtype=bool) & (count < 2)[:, None])
    pos += joined & both
    cnt += both
  expect = np.where(cnt > 0, np.clip(pos / np.maximum(cnt, 1), brm.EPS, 1 - brm.EPS), brm.EPS)
  got = np.asarray(brm.mle_prior(spec, train.layout).rooms)
  np.testing.assert_allclose(got, expect, rtol=1e-5)


def test_learned_prior_recovers_the_hidden_room_prior(spec, houses):
  """The acceptance figure: Spearman ρ ≥ 0.8 with the spec's affinity over 200 training houses (the MLE prior; the
  random-walk estimate, which also counts rooms two doors apart, ranks the pairs less sharply)."""
  train, _ = houses
  rho = {}
  for prior in ("mle", "explore"):
    model = room_prior.learn_prior(RoomNavConfig(prior=prior), spec, train.layout, jax.random.key(0))
    agreement = room_prior.prior_agreement(spec, np.asarray(model.rooms))
    rho[prior] = agreement["spearman"]
  assert rho["mle"] >= 0.8 and rho["explore"] >= 0.7, rho
  agreement = room_prior.prior_agreement(spec, np.asarray(brm.mle_prior(spec, train.layout).rooms))
  assert (
    agreement["neighbours"]["kitchen"]["learned_most"]
    == "dining_room"
    == agreement["neighbours"]["kitchen"]["hidden_most"]
  )


def test_roomnav_targets_and_distances(spec, houses):
  _, test = houses
  L = jax.tree_util.tree_map(np.asarray, test.layout)
  targets = np.asarray(test.target)
  for i in range(len(targets)):
    assert targets[i] in L.room_type[i] and targets[i] != L.room_type[i][L.spawn_cell[i]]
  metres = np.asarray(guided.spawn_metres(spec, test))
  assert np.isfinite(metres).all() and (metres > 0).all()
  # inside a room of the target type the distance is 0; one door away it is the way to that door
  i = 0
  target_cell = int(np.flatnonzero(L.room_type[i] == targets[i])[0])
  centre = make_grid(spec).cell_center[target_cell]
  one = jax.tree_util.tree_map(lambda x: x[i], test.layout)
  assert float(room_distance(spec, one, targets[i], jnp.asarray(centre, jnp.float32))) == 0.0


def test_env_rewards_progress_and_ends_on_arrival(spec):
  env = RoomNav(spec)
  params = jax.jit(env.sample_params)(jax.random.key(3))
  obs, state = env.reset(jax.random.key(0), params)
  assert not bool(obs["room"][params.target])
  d0 = float(room_distance(spec, params.layout, params.target, state.data.qpos[:2]))
  step = jax.jit(env.step)
  _, state2, reward, done, info = step(jax.random.key(0), state, jnp.int32(0), params)
  d1 = float(room_distance(spec, params.layout, params.target, state2.data.qpos[:2]))
  assert float(reward) == pytest.approx(-0.01 + 0.1 * (d0 - d1), abs=1e-4)
  assert not bool(done) and env.num_actions == 3


def test_graph_level_peers_give_the_same_outcomes(spec, houses):
  """The bench's numpy and numba peers play every episode as jaxnav's graph level does, for every high level."""
  train, test = houses
  model = brm.mle_prior(spec, train.layout)
  horizon = 500
  crossings = roadmap.crossings_for(spec, horizon)
  eps = jax.vmap(lambda p, k: roadmap.episode_of(spec, p, k, crossings))(test, jax.random.split(jax.random.key(1), 64))
  play = jax.jit(roadmap.make_play(horizon, spec.num_rooms))
  from jaxnav.bench.roomnav import numba_episodes, numpy_episodes

  for policy in (roadmap.RANDOM, roadmap.PURE, roadmap.BRM):
    ours = np.stack([np.asarray(x) for x in play(model, eps, policy, 30)], 1)
    np.testing.assert_array_equal(ours, numpy_episodes(model, eps, policy, 30, horizon))
    np.testing.assert_array_equal(ours, numba_episodes(model, eps, policy, 30, horizon))
  assert ours[:, 0].mean() > 0.5  # BRM with the roadmap controller reaches most targets in 500 steps


def test_spawn_doors_counts_the_fewest_doors_to_a_target_room(spec, houses):
  """episodes.spawn_doors against a breadth-first search by hand, and the stratified draw fills every bin with
  episodes of its door counts."""
  from jaxnav.tasks.roomnav import episodes

  _, test = houses
  grid = make_grid(spec)
  got = np.asarray(jax.vmap(lambda p: episodes.spawn_doors(spec, p))(test))
  doors = np.asarray(jax.vmap(lambda l: l.room_adjacency(grid))(test.layout))
  kinds, spawns, targets = (np.asarray(x) for x in (test.layout.room_type, test.layout.spawn_cell, test.target))
  for i in range(len(got)):
    dist, frontier = {int(spawns[i]): 0}, [int(spawns[i])]
    while frontier:
      nxt = []
      for c in frontier:
        for n in np.flatnonzero(doors[i, c]):
          if n not in dist:
            dist[n] = dist[c] + 1
            nxt.append(n)
      frontier = nxt
    assert got[i] == min(d for c, d in dist.items() if kinds[i, c] == targets[i]), i
  assert set(got) >= {1, 2} and got.max() >= 3
  drawn = episodes.stratified(RoomNav(spec), 10**6, 6, [1, 2, 3])  # the houses fixture's test seeds, from the first
  np.testing.assert_array_equal(drawn.which, np.repeat([0, 1, 2], 6))
  np.testing.assert_array_equal(np.minimum(drawn.doors, 3), np.repeat([1, 2, 3], 6))
  assert drawn.drawn <= len(got)  # so the shares are those of the fixture's first houses
  np.testing.assert_allclose(drawn.share, np.bincount(np.minimum(got[: drawn.drawn], 3) - 1, minlength=3) / drawn.drawn)


def test_pooled_success_is_an_interval_over_the_seeds_own_means():
  """Over 3 seeds: each seed's bin means, weighted by the bins' share, then a Student t over the 3 seeds' values
  (t(2) = 4.303), by hand; the per-seed values are saved. One seed: a normal interval over its episodes."""
  from jaxnav.tasks.roomnav.evaluate import pooled

  x = np.array(
    [[1, 0, 1, 1, 1], [0, 0, 0, 1, 0], [1, 1, 1, 0, 1]], float
  )  # 3 seeds x (2 episodes of bin 0, 3 of bin 1)
  which, share = np.array([0, 0, 1, 1, 1]), np.array([0.75, 0.25, 0.0])  # bin 2: no episodes
  got = pooled(x, which, share)
  bin0, bin1 = np.array([0.5, 0.0, 1.0]), np.array([1.0, 1 / 3, 2 / 3])
  overall = 0.75 * bin0 + 0.25 * bin1  # each seed's weighted success: 0.625, 0.0833, 0.9167
  half = lambda v: 4.302653 * np.std(v, ddof=1) / np.sqrt(3)  # noqa: E731
  np.testing.assert_allclose(got["per_seed"], overall)
  assert got["mean"] == pytest.approx(overall.mean()) and got["ci"] == pytest.approx(half(overall), rel=1e-5)
  assert got["bins"][1]["mean"] == pytest.approx(bin1.mean()) and got["bins"][1]["ci"] == pytest.approx(half(bin1))
  np.testing.assert_allclose(got["bins"][0]["per_seed"], bin0)
  assert got["bins"][0]["episodes"] == 6 and got["bins"][2]["episodes"] == 0 and got["bins"][2]["mean"] is None
  one = pooled(x[:1], which, share)  # one seed: over episodes, and the seeds' spread is not in it
  assert one["mean"] == pytest.approx(overall[0]) and one["bins"][0]["ci"] == pytest.approx(
    1.96 * np.std([1, 0], ddof=1) / np.sqrt(2)
  )


def test_compacted_planner_gives_the_full_batch_outcomes(spec, houses):
  """The planner on the deciding episodes only (gathered into a buffer of 4 of 64: the first crossing, when all
  decide, falls back to the full batch; later ones fit), and the running episodes gathered into smaller batches,
  give every episode the outcomes of planning and stepping them all."""
  train, test = houses
  model = brm.mle_prior(spec, train.layout)
  horizon = 300
  crossings = roadmap.crossings_for(spec, horizon)
  eps = jax.vmap(lambda p, k: roadmap.episode_of(spec, p, k, crossings))(test, jax.random.split(jax.random.key(2), 64))
  full = jax.jit(roadmap.make_play(horizon, spec.num_rooms, buffer=64, stages=(64,)))(model, eps, roadmap.BRM, 20)
  compact = jax.jit(roadmap.make_play(horizon, spec.num_rooms, buffer=4, stages=(64,)))(model, eps, roadmap.BRM, 20)
  for a, b in zip(full, compact):
    np.testing.assert_array_equal(a, b)
  assert np.asarray(full[2]).sum() > 2 * 64  # decisions after the first: the compacted path planned them
  # and the running episodes gathered into batches of 16 and then 4 (planning 8 and 2 deciders at a time)
  staged = jax.jit(roadmap.make_play(horizon, spec.num_rooms, buffer=4, stages=(64, 16, 4)))
  for policy in (roadmap.RANDOM, roadmap.PURE, roadmap.BRM):
    a = jax.jit(roadmap.make_play(horizon, spec.num_rooms, buffer=64, stages=(64,)))(model, eps, policy, 20)
    for x, y in zip(a, staged(model, eps, policy, 20)):
      np.testing.assert_array_equal(x, y)
  assert (np.asarray(full[1]) > horizon).any()  # an episode runs to the horizon: every batch played it
  # and under vmap over models (the recipe's graph level), where the conds run both branches
  models = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), model)._replace(psi0=jnp.array([brm.PSI_0, 0.01]))
  both = jax.jit(
    jax.vmap(roadmap.make_play(horizon, spec.num_rooms, buffer=4, stages=(64, 16, 4)), (0, None, None, None))
  )
  for k in range(2):
    alone = jax.jit(roadmap.make_play(horizon, spec.num_rooms, stages=(64,)))
    one = alone(jax.tree_util.tree_map(lambda x: x[k], models), eps, roadmap.BRM, 20)
    for x, y in zip(one, both(models, eps, roadmap.BRM, 20)):
      np.testing.assert_array_equal(x, y[k])


def test_controller_returns_are_discounted_per_decision():
  from jaxnav.tasks.roomnav.controller import returns

  decided = jnp.array([[1], [0], [1], [0], [0]], bool)
  success = jnp.array([[0], [0], [0], [0], [1]], bool)
  steps = guided.Step(
    jnp.ones((5, 1), bool), decided, jnp.zeros((5, 1, 4)), jnp.zeros((5, 1), jnp.int32), jnp.zeros((5, 1, 2)), success
  )
  g = np.asarray(returns(steps, 0.1, 2.0, 0.9))[:, 0]
  assert g[2] == pytest.approx(-0.1 + 2.0)  # the last proposal and the success after it
  assert g[0] == pytest.approx(-0.1 + 0.9 * (-0.1 + 2.0))  # one proposal earlier: discounted once


@pytest.mark.parametrize(
  "argv, message",
  [
    (["--exploration-steps", "abc"], "take numbers"),
    (["--psi0", "2"], "probabilities in (0, 1)"),
    (["--distance-bins", "5,3"], "increasing edges"),
    (["--prior-houses", "9999"], "exceeds --pool"),
    (["--door-bins", "2,4"], "starting at 1"),
  ],
)
def test_bad_roomnav_settings_exit_2(argv, message, capsys, tmp_path):
  out = tmp_path / "never"
  with pytest.raises(SystemExit) as e:
    raise SystemExit(train_main(["--task", "roomnav", *argv, "--out", str(out)]))
  err = capsys.readouterr().err
  assert e.value.code == 2 and message in err and err.count("\n") == 1, err
  assert not out.exists()


def test_run_compares_policies_on_paired_episodes_and_draws_brms_figures(trained):
  """tests/test_cli.py's tiny roomnav run: each comparison is the difference of its two policies' success at every
  H, and BRM's figures are drawn."""
  _, out = trained("roomnav", "none")
  summary = json.loads((out / "summary.json").read_text())
  for label, rows in summary["comparisons"].items():
    first, other = (name.split(" (")[0] for name in label.split(" − "))
    for h, row in rows.items():
      assert row["diff"] == pytest.approx(summary[first][h]["success"] - summary[other][h]["success"]), (label, h)
  for png in ("success_vs_distance.png", "controller_vs_brm.png", "prior.png", "roadmap.png", "subpolicy_curves.png"):
    assert (out / png).stat().st_size > 10_000, png
