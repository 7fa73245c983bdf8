"""The objnav study: GAE and the PPO/A2C losses against hand computations, a tiny house learnt end to end, one
compilation per chunk size, the CLIs on a tiny run (train, eval, bad input)."""

import dataclasses
import json
import shutil

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny import CASES, tiny_config, tiny_spec

from jaxnav import checkpoint, load_policy, stats
from jaxnav.algos import a2c_ppo as ac
from jaxnav.algos.on_policy import Learning, block_minibatches
from jaxnav.envs.objnav import ACTIONS, DONE
from jaxnav.eval import main as eval_main
from jaxnav.eval import overridden
from jaxnav.fit import fit
from jaxnav.policy import export_policy
from jaxnav.spec import SpecError
from jaxnav.splits import SPLITS
from jaxnav.tasks.keys.config import KeysConfig
from jaxnav.tasks.objnav import compare
from jaxnav.tasks.objnav import evaluate as ev
from jaxnav.tasks.objnav.checks import check_splits
from jaxnav.tasks.objnav.config import ObjNavConfig, SavnConfig
from jaxnav.tasks.objnav.policy import choose
from jaxnav.tasks.objnav.trainer import make_net, make_trainer, state_sharding, training_tasks
from jaxnav.train import main as train_main
from jaxnav.train import parse


def numpy_gae(rewards, values, dones, last_value, gamma, lam):
  """GAE as a loop over time, the textbook recursion."""
  T = len(rewards)
  adv = np.zeros_like(values)
  next_adv = np.zeros_like(last_value)
  for t in reversed(range(T)):
    next_value = last_value if t == T - 1 else values[t + 1]
    keep = 1.0 - dones[t]
    delta = rewards[t] + gamma * next_value * keep - values[t]
    next_adv = delta + gamma * lam * keep * next_adv
    adv[t] = next_adv
  return adv, adv + values


def test_gae_matches_a_numpy_reference():
  rng = np.random.default_rng(0)
  T, B = 7, 5
  rewards, values = rng.normal(size=(T, B)).astype(np.float32), rng.normal(size=(T, B)).astype(np.float32)
  dones, last = (rng.random((T, B)) < 0.3).astype(np.float32), rng.normal(size=B).astype(np.float32)
  for gamma, lam in ((0.99, 1.0), (0.9, 0.95), (0.5, 0.0)):
    adv, ret = ac.gae(jnp.asarray(rewards), jnp.asarray(values), jnp.asarray(dones), jnp.asarray(last), gamma, lam)
    want_adv, want_ret = numpy_gae(rewards, values, dones, last, gamma, lam)
    np.testing.assert_allclose(adv, want_adv, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ret, want_ret, rtol=1e-5, atol=1e-6)


def test_gae_bootstraps_a_time_limit_cut_off_but_not_a_terminal_done():
  """One env, five steps: a cut-off at step 1 (auto-reset after it), a successful Done at step 3, a running
  episode at the end; γ 0.9, λ 0.5, worked by hand."""
  rewards = jnp.array([-0.01, -0.01, -0.01, 5.0, -0.01])[:, None]
  values = jnp.array([1.0, 2.0, 0.5, 1.5, 0.2])[:, None]
  dones = jnp.array([0, 1, 0, 1, 0], bool)[:, None]
  truncated = jnp.array([0, 1, 0, 0, 0], bool)[:, None]
  final_values = jnp.array([9.0, 3.0, 9.0, 9.0, 9.0])[:, None]  # read only where truncated
  last = jnp.array([0.4])
  adv, ret = ac.gae(rewards, values, dones, last, 0.9, 0.5, truncated, final_values)
  # δ4 = −0.01 + 0.9·0.4 − 0.2 = 0.15; δ3 = 5 − 1.5 = 3.5 (terminal: no bootstrap, no carry);
  # A2 = (−0.01 + 0.9·1.5 − 0.5) + 0.45·3.5 = 2.415; δ1 = −0.01 + 0.9·3.0 − 2.0 = 0.69 (the cut-off's last
  # observation is worth 3.0; nothing carries over from the next episode); A0 = 0.79 + 0.45·0.69 = 1.1005
  np.testing.assert_allclose(adv[:, 0], [1.1005, 0.69, 2.415, 3.5, 0.15], rtol=1e-5)
  np.testing.assert_allclose(ret[:, 0], [2.1005, 2.69, 2.915, 5.0, 0.35], rtol=1e-5)
  cut, _ = ac.gae(rewards, values, dones, last, 0.9, 0.5)  # without the flag a cut-off counts as terminal
  assert float(cut[1, 0]) == pytest.approx(-2.01)


def test_ppo_loss_on_a_hand_computed_case():
  """Two steps, two actions: ratios 2 and 0.5 hit both clips; values inside and outside the value clip."""
  logits = jnp.log(jnp.array([[0.8, 0.2], [0.2, 0.8]]))  # π(a=0) = 0.8, π(a=0) = 0.2
  actions = jnp.array([0, 0])
  old = jnp.log(jnp.array([0.4, 0.4]))  # ratios 2.0 and 0.5
  adv = jnp.array([1.0, -1.0])
  values, old_values, returns = jnp.array([1.0, 0.0]), jnp.array([0.5, 0.1]), jnp.array([2.0, 1.0])
  loss, m = ac.ppo_loss(
    logits, values, actions, old, old_values, adv, returns, clip=0.2, value_coef=0.5, entropy_coef=0.1, normalise=False
  )
  # policy: step 1 min(2·1, 1.2·1) = 1.2; step 2 min(0.5·−1, 0.8·−1) = −0.8; −mean = −0.2
  assert m["policy_loss"] == pytest.approx(-0.2, abs=1e-6)
  # value: step 1 max((1−2)², (0.5+0.2−2)²) = max(1, 1.69) = 1.69; step 2 max((0−1)², (0.1−0.1−1)²) = 1; ½·mean
  assert m["value_loss"] == pytest.approx(0.5 * (1.69 + 1.0) / 2, abs=1e-6)
  entropy = -(0.8 * np.log(0.8) + 0.2 * np.log(0.2))
  assert m["entropy"] == pytest.approx(entropy, abs=1e-6)
  assert m["clip_fraction"] == pytest.approx(1.0)
  assert loss == pytest.approx(-0.2 + 0.5 * 0.6725 - 0.1 * entropy, abs=1e-5)


def test_a2c_loss_on_a_hand_computed_case():
  logits = jnp.log(jnp.array([[0.5, 0.5], [0.25, 0.75]]))
  loss, m = ac.a2c_loss(
    logits,
    jnp.array([1.0, 2.0]),
    jnp.array([1, 1]),
    jnp.array([2.0, -1.0]),
    jnp.array([0.0, 2.0]),
    value_coef=0.5,
    entropy_coef=0.0,
  )
  policy = -(np.log(0.5) * 2.0 + np.log(0.75) * -1.0) / 2
  assert m["policy_loss"] == pytest.approx(policy, abs=1e-6)
  assert m["value_loss"] == pytest.approx(0.5 * (1.0 + 0.0) / 2, abs=1e-6)
  assert loss == pytest.approx(policy + 0.5 * 0.25, abs=1e-6)


def test_ppo_minibatches_shuffle_within_each_block():
  """Every env once per epoch; each minibatch takes an equal share of every block of envs."""
  T, B, M, shards = 3, 16, 4, 2
  envs = jnp.broadcast_to(jnp.arange(B), (T, B))
  (mb,) = block_minibatches(jax.random.key(0), (envs,), B, M, shards)  # (M, T, B/M)
  mb = np.asarray(mb)
  assert mb.shape == (M, T, B // M) and (mb == mb[:, :1]).all()  # whole sequences move together
  assert sorted(mb[:, 0].ravel()) == list(range(B))
  blocks = mb[:, 0] // (B // shards)  # (M, B/M) the block of each env
  assert (blocks.reshape(M, shards, -1) == np.arange(shards)[None, :, None]).all()
  assert not (mb[:, 0].ravel() == np.arange(B)).all()  # shuffled


def test_a_ppo_update_is_the_same_on_one_device_and_on_two():
  """Sharding the env batch changes no result: one PPO update (shuffled in 2 blocks, --shuffle-blocks) of the env
  batch split over both host devices (conftest) gives the parameters it gives on one, to float tolerance. The
  study passes the trainer no device count (the shuffle is a learning setting), so this is the whole of it."""
  learning = Learning(shuffle_blocks=2, minibatches=2, epochs=1)
  cfg = dataclasses.replace(tiny_config(), envs=8, seeds=1, learning=learning)
  spec = tiny_spec()
  trainer = make_trainer(cfg, spec, "ppo")
  tasks = jax.jit(lambda: training_tasks(trainer, cfg))()
  init = jax.jit(trainer.init)(jax.random.key(0), tasks)
  ran = []
  for d in (1, 2):
    state = init if d == 1 else jax.device_put(init, state_sharding(d, init))
    ran.append(jax.jit(lambda s, t: trainer.run(s, 1, t)[0].params)(state, tasks))
  for a, b in zip(*map(jax.tree_util.tree_leaves, ran)):
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def tiny():
  spec, cfg = tiny_spec(), tiny_config()
  trainer = make_trainer(cfg, spec, "a2c")
  tasks = jax.jit(lambda: training_tasks(trainer, cfg))()
  return spec, cfg, trainer, tasks


def test_chunks_compile_once_per_size_and_a_resumed_chunk_ends_where_the_run_does(tiny, tmp_path):
  """fit reuses one compiled program for every chunk of the same length (the trainer is traced once per size);
  the objnav state (LSTM carries, typed keys, the env batch) round-trips through a resumable checkpoint, and the
  chunk after it ends bitwise where the uninterrupted run does (the pool is rebuilt, not saved)."""
  spec, cfg, trainer, tasks = tiny
  traces, programs = [], {}

  def chunk(s, n, t):
    traces.append(n)
    s, c = trainer.run(s, n, t)
    return s, {k: c[k] for k in curves}

  state = jax.jit(trainer.init)(jax.random.key(1), tasks)
  curves = {k: np.full((cfg.seeds, 7), np.nan, np.float32) for k in ("success", "episodes")}
  state, _ = fit(
    chunk,
    state,
    curves,
    total=7,
    chunk=2,
    checkpoint_every=100,
    save=lambda *a: None,
    log=lambda *a: None,
    programs=programs,
    args=(tasks,),
  )
  assert traces == [2, 1] and int(state.update) == 7  # chunks 2, 2, 2 and a last 1
  assert np.isfinite(curves["success"]).all()

  two = programs[2]  # the compiled 2-update chunk, again
  half, _ = two(jax.jit(trainer.init)(jax.random.key(2), tasks), tasks)
  straight, _ = two(half, tasks)
  path = checkpoint.save(tmp_path / "a2c.npz", {"state": jax.device_get(half)}, {"task": "objnav"})
  loaded, _ = checkpoint.load(path, {"state": jax.eval_shape(trainer.init, jax.random.key(2), tasks)})
  resumed, _ = two(jax.device_put(loaded["state"]), jax.jit(lambda: training_tasks(trainer, cfg))())
  for a, b in zip(jax.tree_util.tree_leaves(straight.params), jax.tree_util.tree_leaves(resumed.params)):
    np.testing.assert_array_equal(a, b)
  assert int(resumed.update) == 4 and traces == [2, 1]


def test_bad_input_exits_2(tmp_path, capsys):
  keys_ckpt = tmp_path / "keys.npz"
  checkpoint.save(keys_ckpt, {"w": np.zeros(3)}, {"task": "keys"})
  for argv, message in (
    (["--task", "objnav", "--algo", "sarsa"], "--algo 'sarsa' is unknown"),
    (["--task", "objnav", "--agent", "gtn"], "--agent 'gtn' is unknown"),
    (
      ["--task", "objnav", "--algo", "a2c", "--envs", "3", "--devices", "2"],
      "3 envs per seed does not divide evenly over 2",
    ),
    (["--task", "objnav", "--envs", "0"], "--envs must be at least 1"),
    (["--task", "objnav", "--rollout", "-2"], "--rollout must be at least 1"),
    (["--task", "objnav", "--algo", "ppo", "--envs", "6", "--minibatches", "4"], "does not divide --envs 6"),
    (["--task", "objnav", "--pool", "2000000"], "must be at least --pool"),
    (["--task", "objnav", "--held-out-targets", "unicorn"], "'unicorn' is not a target"),
    (["--task", "objnav", "--lr", "0"], "--lr must be positive"),
    (["--task", "objnav", "--min-moves", "-1"], "--min-moves must be at least 0"),
    (["--task", "objnav", "--pilot-gate", "2"], "--pilot-gate 2.0 must lie in [0, 1]"),
    (["--task", "objnav", "--min-moves", "100000"], "--min-moves 100000: none of 256 unseen houses"),
    (["--task", "objnav", "--validation-seed", "1000100"], "overlap the test houses from --unseen-seed 1000000"),
    (["--task", "objnav", "--validation-seed", "100"], "--validation-seed 100 must be at least --pool"),
    (["--task", "objnav", "--splits", "test"], "--splits 'test' is unknown"),
    (["--task", "objnav", "--splits", "validation,validation"], "--splits 'validation' is unknown or named twice"),
    (["--task", "objnav", "--train-tasks", "near"], "--train-tasks 'near' is unknown"),
    (["--task", "objnav", "--false-done", "0.5"], "--false-done 0.5: a reward for a false Done"),
  ):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as e:
      code = train_main(argv + ["--out", str(out)])
      raise SystemExit(code)
    err = capsys.readouterr().err
    assert e.value.code == 2 and message in err and err.count("\n") == 1, (argv, err)
    assert not out.exists()
  code = eval_main(["--task", "objnav", "--checkpoint", str(keys_ckpt), "--out", str(tmp_path / "e")])
  err = capsys.readouterr().err
  assert code == 2 and "not objnav" in err and err.count("\n") == 1


def test_run_scores_every_split_replays_the_c_twin_and_plots(trained):
  """tests/test_cli.py's tiny objnav run: every policy (greedy, sampled, random) on every split with its CIs, the
  C twin's replay of the first episodes with the same outcomes (here one success, one failure), and the figures
  and the video of the best run."""
  _, out = trained("objnav", "none")
  summary = json.loads((out / "summary.json").read_text())
  for agent in ("ppo", "ppo_sampled", "random"):
    for split in SPLITS:
      assert {"success", "success_ci", "spl", "spl_ci", "success_l5", "spl_l5"} <= set(summary[agent][split])
  for split in ("unseen_scenes", "unseen_targets", "validation"):  # seen_scenes: the 8 pool tasks, searched or not
    d = summary["episode_distances"][split]  # every task needs a search: --min-moves 5, the target out of view
    assert d["not_navigable"] == 0 and d["moves_min"] >= 5 and d["episodes"] == 8
    assert {"soft_spl", "to_success", "false_stop", "length", "by_distance"} <= set(summary["ppo"][split])
  twin = summary["c_twin"]["ppo"]
  assert twin["episodes"] == summary["run"]["seeds"] * 2
  assert twin["same_outcome"] == 1.0 and twin["c_success"] == twin["mjx_success"]  # the C twin plays them alike
  for png in ("curves.png", "trajectories.png"):
    assert (out / png).stat().st_size > 10_000, png
  gif = (out / "video.gif").read_bytes()  # the best run's episodes, frame by frame
  assert gif[:6] == b"GIF89a" and len(gif) > 20_000
  assert json.loads((out / "config.json").read_text())["devices"] == 2  # omitted: both of conftest's host devices


def test_the_main_job_is_mgrl_with_ppo_in_the_mjx_houses():
  """`python -m jaxnav.train` with no flags: the graph comparison's best agent and learner, every device."""
  name, _, _, cfg, run = parse([])
  assert name == "objnav" and cfg.agent == ("mgrl",) and cfg.algo == ("ppo",) and cfg.seeds == 1
  assert cfg.network.target == "word" and cfg.learning.anneal and cfg.priors.structure_count == 1000
  assert run.devices == 0 and run.process_id == -1  # resolved when jax starts: every device, the cluster's rank


def test_a_run_loads_as_a_policy_that_plays_the_gymnasium_env(trained, tiny_spec_file, tmp_path):
  """jaxnav.load_policy: the run's best agent at its best seed on validation acts in the gymnasium env; that seed
  exported alone (the weights one commits) loads as the same policy and chooses the same actions."""
  _, out = trained("objnav", "none")
  policy = load_policy(out, spec=tiny_spec_file)
  per_seed = json.loads((out / "summary.json").read_text())["ppo"]["validation"]["per_seed"]["success"]
  assert policy.agent == "ppo" and per_seed[policy.seed] == max(per_seed)
  again = load_policy(export_policy(out, tmp_path / "weights", spec=tiny_spec_file).parent.parent, spec=tiny_spec_file)
  assert again.seed == 0 and again.agent == "ppo"
  env = gym.make("jaxnav/ObjectNav-v0", spec=str(tiny_spec_file))
  obs, _ = env.reset(seed=0)
  carry, carry_again = policy.initial_carry(), again.initial_carry()
  for _ in range(env.spec.max_episode_steps):
    action, carry = policy.act(obs, carry)
    same, carry_again = again.act(obs, carry_again)
    assert int(action) == int(same) and env.action_space.contains(int(action))
    obs, _, terminated, truncated, _ = env.step(action)
    if terminated or truncated:
      break
  with pytest.raises(checkpoint.CheckpointError, match="no trained agent 'nope'"):
    load_policy(out, agent="nope", spec=tiny_spec_file)


def test_the_policy_chosen_is_the_best_agent_at_its_best_seed_on_validation():
  """Mean validation success picks the agent, its best seed the seed; a named agent gets its own best seed."""
  per_seed = {"ppo": [0.3, 0.5, 0.4], "mgrl_ppo": [0.6, 0.2, 0.5]}  # means 0.40 and 0.43
  trained = dict.fromkeys(["ppo", "mgrl_ppo", "gtn_critic_ppo"])
  assert choose(per_seed, trained, None, None) == ("mgrl_ppo", 0)
  assert choose(per_seed, trained, "ppo", None) == ("ppo", 1)
  assert choose(per_seed, trained, "gtn_critic_ppo", None) == ("gtn_critic_ppo", 0)  # not scored per seed
  assert choose({}, trained, None, 2) == ("ppo", 2)  # no summary: the run's first


def test_score_counts_spl_soft_spl_false_stops_lengths_and_distance_bins_by_hand():
  """One seed, four episodes: a success from 3 moves, a false Done from 7 (half-way there), a time-out from 12 (no
  nearer than it began), a success from 25 after a detour."""
  nan = np.nan
  episodes = ev.Episodes(
    success=np.array([[True, False, False, True]]),
    steps=np.array([[4, 2, 30, 28]]),
    metres=np.array([[1.0, 0.5, 6.0, 10.0]]),
    done_at=np.array([[[0.0, 0.0], [1.0, 1.0], [nan, nan], [2.0, 2.0]]]),
    path=np.zeros((30, 1, 4, 2)),
    to_success=np.array([[0.0, 0.875, 4.0, 0.0]]),
  )
  facts = {"optimal_metres": np.array([0.75, 1.75, 3.0, 6.25]), "optimal_steps": np.array([3, 7, 12, 25])}
  s = ev.score(episodes, facts)
  assert s["success"] == 0.5 and s["false_stop"] == 0.25 and s["length"] == 16.0
  assert s["success_l5"] == pytest.approx(1 / 3) and s["spl"] == pytest.approx((0.75 + 6.25 / 10) / 4)
  # Soft-SPL: progress 1, 0.5 (driven 0.5 of 1.75: efficiency 1), 0 (ended farther off), 1 × 6.25 / 10
  assert s["soft_spl"] == pytest.approx((0.75 / 1.0 + 0.5 + 0.0 + 6.25 / 10) / 4)
  assert s["to_success"] == pytest.approx((0.875 + 4.0) / 4)
  assert {k: (v["success"], v["episodes"]) for k, v in s["by_distance"].items()} == {
    "0-4": (1.0, 1),
    "5-9": (0.0, 1),
    "10-19": (0.0, 1),
    "20+": (1.0, 1),
  }


def test_the_splits_houses_are_disjoint():
  """The default layout seeds of every objnav study: training [0, pool), validation and the unseen test splits
  (each searching eval_episodes × search_tries seeds) never share a house."""
  for cfg in (ObjNavConfig(), SavnConfig(), tiny_config()):
    sc = cfg.scenes
    span = cfg.eval_episodes * sc.search_tries
    ranges = {
      "training": range(sc.pool),
      "validation": range(sc.validation_seed, sc.validation_seed + span),
      "unseen": range(sc.unseen_seed, sc.unseen_seed + span),
    }
    for a, b in (("training", "validation"), ("training", "unseen"), ("validation", "unseen")):
      assert not set(ranges[a]) & set(ranges[b]), (type(cfg).__name__, a, b)
    check_splits(sc, cfg.eval_episodes)  # and the config's own check agrees


def test_claims_name_identical_policies_apart_from_noise():
  """Paired over 3 seeds × 40 episodes: an agent whose every episode matches another's (success, SPL and length)
  gets "identical policies"; one that differs only in lengths is "within noise"; a clear gap "holds"."""
  rng = np.random.default_rng(0)
  base = {"success": rng.random((3, 40)) < 0.2}
  base["spl"], base["steps"] = base["success"] * 0.5, rng.integers(1, 200, (3, 40))
  outcomes = {
    split: {
      "a2c": base,
      "gcn_input": dict(base),
      "mgrl": {**base, "steps": base["steps"] + 1},
      "mgrl_graph_only": dict(base),
      "random": {"success": np.zeros((3, 40), bool), "spl": np.zeros((3, 40)), "steps": base["steps"]},
    }
    for split in SPLITS
  }
  verdicts = {r["claim"]: r["unseen_scenes"]["success"]["verdict"] for r in compare.claims(outcomes)}
  assert verdicts["gcn_input > a2c"] == "identical policies"
  assert verdicts["mgrl > a2c"] == "within noise"
  assert verdicts["a2c > random"] == "holds"
  # the same claims between the PPO runs of the same agents
  names = {"a2c": "ppo", "gcn_input": "gcn_input_ppo", "mgrl": "mgrl_ppo", "random": "random"}
  names["mgrl_graph_only"] = "mgrl_graph_only_ppo"
  ppo = {split: {names[a]: v for a, v in runs.items()} for split, runs in outcomes.items()}
  ppo_verdicts = {r["claim"]: r["unseen_scenes"]["success"]["verdict"] for r in compare.claims(ppo, "ppo")}
  assert ppo_verdicts["gcn_input_ppo > ppo"] == "identical policies"
  assert ppo_verdicts["mgrl_ppo > ppo"] == "within noise" and ppo_verdicts["ppo > random"] == "holds"
  # each claim's primary split is the paper's: MGRL's full-over-graph-only on seen scenes, its reversal on new ones
  split = {r["claim"]: r["split"] for r in compare.claims(outcomes)}
  assert split["mgrl > mgrl_graph_only"] == "seen_scenes" and split["mgrl_graph_only > mgrl"] == "unseen_scenes"
  assert all("unseen_targets" not in r for r in compare.claims(outcomes, unseen_targets=False))


def test_the_primary_test_is_the_sampled_policy_on_the_papers_split():
  """With both policies scored, each claim is tested for the sampled one (the primary measure: "underpowered" where
  its half-width on the paper's split is over the goal) and for the argmax beside it (never "underpowered")."""
  rng = np.random.default_rng(1)
  noisy = {"success": rng.random((3, 40)) < 0.5, "spl": rng.random((3, 40)), "steps": rng.integers(1, 200, (3, 40))}
  flat = {"success": np.zeros((3, 40), bool), "spl": np.zeros((3, 40)), "steps": np.ones((3, 40), int)}
  runs = {"ppo": noisy, "mgrl_ppo": flat, "random": flat}
  outcomes = {split: {**runs, "ppo_sampled": noisy, "mgrl_ppo_sampled": flat} for split in SPLITS}
  rows = {(r["claim"], r["policy"]): r for r in compare.claims(outcomes, "ppo")}
  sampled, greedy = rows["mgrl_ppo_sampled > ppo_sampled", "sampled"], rows["mgrl_ppo > ppo", "greedy"]
  assert sampled["split"] == "unseen_scenes" and sampled["unseen_scenes"]["success"]["verdict"] == "reversed"
  assert greedy["unseen_scenes"]["success"]["verdict"] == "reversed"
  # a difference of 0 with a wide interval: underpowered for the primary test only
  outcomes = {split: {**runs, "mgrl_ppo": noisy, "ppo_sampled": flat, "mgrl_ppo_sampled": noisy} for split in SPLITS}
  outcomes = {s: {**o, "ppo_sampled": {**noisy, "success": noisy["success"][::-1]}} for s, o in outcomes.items()}
  row = {(r["claim"], r["policy"]): r for r in compare.claims(outcomes, "ppo")}[
    "mgrl_ppo_sampled > ppo_sampled", "sampled"
  ]
  assert row["unseen_scenes"]["success"]["verdict"].startswith("underpowered (needs ")
  assert not row["seen_scenes"]["success"]["verdict"].startswith("underpowered")


def test_the_adaptation_against_itself_frozen_has_the_tighter_goal():
  """savn against its own θ₀ with the inner steps off, paired over 3 seeds, mean difference 0 and a 95 % half-width
  of 5.5 points: "underpowered" under that claim's 5-point goal, while the same numbers between two separately
  trained runs (the 6-point goal) are "within noise"."""
  # per-seed mean differences −a, 0, +a: sd a, half-width t(2)·a/√3 = 0.055
  d = np.array([-1.0, 0.0, 1.0]) * 0.055 * np.sqrt(3) / stats.t975(2)
  worse = np.zeros((3, 50))
  better = worse + d[:, None]
  run = lambda x: {"success": x, "spl": x, "steps": np.ones((3, 50), int)}  # noqa: E731
  sampled = {"savn_frozen_sampled": run(worse), "savn_sampled": run(better), "a2c_sampled": run(worse)}
  outcomes = {s: sampled for s in SPLITS}
  outcomes = {s: {**o, **{k.removesuffix("_sampled"): v for k, v in o.items()}} for s, o in outcomes.items()}
  rows = {(r["claim"], r["policy"]): r["unseen_scenes"]["success"] for r in compare.claims(outcomes)}
  frozen, apart = rows["savn_sampled > savn_frozen_sampled", "sampled"], rows["savn_sampled > a2c_sampled", "sampled"]
  assert abs(frozen["ci"] - 0.055) < 1e-9 and frozen["goal"] == compare.ADAPTATION_GOAL
  assert frozen["verdict"].startswith("underpowered (needs ") and apart["verdict"] == "within noise"


def test_a_failed_pilot_gate_stops_the_comparison(tiny_spec_file, tmp_path, capsys):
  """The first run (the plain network) scored against an unreachable gate: the graph agent after it never trains,
  no comparison is made, and the summary and the output say why."""
  out = tmp_path / "gated"
  flags = ["--task", "objnav", "--spec", str(tiny_spec_file), *CASES["objnav", "none"][1], "--out", str(out)]
  assert train_main(flags + ["--agent", "plain,gcn_input", "--pilot-gate", "1", "--c-twin-episodes", "0"]) == 0
  summary = json.loads((out / "summary.json").read_text())
  gate = summary["pilot_gate"]
  assert gate["run"] == "ppo" and not gate["passed"] and gate["success"] < 1
  assert "FAILED, no comparison is run" in capsys.readouterr().out
  assert "claims" not in summary and "gcn_input_ppo" not in summary["run"]
  assert (out / "pilot" / "table.md").exists() and not (out / "checkpoints" / "gcn_input_ppo.npz").exists()


def test_a2c_can_normalise_its_advantages():
  """With normalise, the policy loss is that of the standardised advantages (mean 0, std 1)."""
  logits = jnp.log(jnp.array([[0.5, 0.5], [0.9, 0.1], [0.2, 0.8]]))
  actions, values, returns = jnp.array([0, 0, 1]), jnp.zeros(3), jnp.zeros(3)
  adv = jnp.array([1.0, 2.0, 6.0])
  z = (adv - adv.mean()) / adv.std()
  _, m = ac.a2c_loss(logits, values, actions, adv, returns, 0.5, 0.0, normalise=True)
  _, want = ac.a2c_loss(logits, values, actions, z, returns, 0.5, 0.0)
  assert m["policy_loss"] == pytest.approx(float(want["policy_loss"]), rel=1e-5)
  _, raw = ac.a2c_loss(logits, values, actions, adv, returns, 0.5, 0.0)
  assert abs(float(raw["policy_loss"]) - float(want["policy_loss"])) > 0.1


def test_eval_scores_another_set_of_unseen_houses(trained, tmp_path, capsys):
  """--unseen-seed moves the unseen splits to other new houses; the training houses' split is scored as before;
  --min-moves 0 --splits validation scores the papers' episodes on validation alone; a seed inside the training
  pool, or a task without unseen houses, exits 2 with one line."""
  base, out = trained("objnav", "none")
  again = tmp_path / "other"
  assert eval_main(base + ["--checkpoint", str(out), "--unseen-seed", "3000000", "--out", str(again)]) == 0
  first, other = (json.loads((d / "summary.json").read_text()) for d in (out, again))
  assert other["run"]["config"]["scenes"]["unseen_seed"] == 3000000
  assert other["ppo"]["seen_scenes"] == first["ppo"]["seen_scenes"]
  assert other["episode_distances"]["unseen_scenes"] != first["episode_distances"]["unseen_scenes"]
  papers = tmp_path / "papers"  # the unfiltered episodes, on the validation split alone
  assert (
    eval_main(base + ["--checkpoint", str(out), "--min-moves", "0", "--splits", "validation", "--out", str(papers)])
    == 0
  )
  scored = json.loads((papers / "summary.json").read_text())
  assert set(scored["ppo"]) == {"validation"} and set(scored["episode_distances"]) == {"validation"}
  assert scored["run"]["config"]["scenes"]["min_moves"] == 0
  code = eval_main(base + ["--checkpoint", str(out), "--unseen-seed", "3", "--out", str(tmp_path / "never")])
  err = capsys.readouterr().err
  assert code == 2 and "must be at least --pool" in err and err.count("\n") == 1
  assert not (tmp_path / "never").exists()
  with pytest.raises(SpecError, match="--unseen-seed: --task keys has no unseen houses"):
    overridden(KeysConfig(), "keys", unseen_seed=5)
  with pytest.raises(SpecError, match="--min-moves must be at least 0"):
    overridden(tiny_config(), "objnav", min_moves=-3)


def test_a_finished_run_resumed_with_other_evaluation_settings_is_scored_again(trained, tmp_path, capsys):
  """--resume of a finished run may change its evaluation settings alone: nothing trains again, the scores and the
  training timings are the run's (here one trajectory drawn instead of two) and config.json records the change;
  any other setting is still refused."""
  _, out = trained("objnav", "none")
  again = tmp_path / "again"
  shutil.copytree(out, again)
  assert train_main(["--resume", str(again), "--trajectories", "1"]) == 0
  assert "resuming at update" in capsys.readouterr().out
  first, second = (json.loads((d / "summary.json").read_text()) for d in (out, again))
  assert second["ppo"] == first["ppo"] and second["run"] == first["run"]
  config, before = (json.loads((d / "config.json").read_text()) for d in (again, out))
  assert config["trajectories"] == config["resolved"]["trajectories"] == 1
  assert config == {**before, "trajectories": 1, "resolved": {**before["resolved"], "trajectories": 1}}
  with pytest.raises(SystemExit) as e:
    train_main(["--resume", str(again), "--lr", "0.5"])
  assert e.value.code == 2 and "--lr 0.5 differs" in capsys.readouterr().err


@pytest.mark.slow  # ~2 min of compiling in two processes; CI has tests/test_workflow.py's two-process keys run
def test_two_processes_train_like_two_devices(trained, tmp_path, two_processes):
  """The tiny objnav PPO run (its env batch over 2 devices): in 2 processes of one device each (Gloo collectives)
  the same training curves as in one process, to float tolerance; process 0 writes the run."""
  base, out = trained("objnav", "none")
  assert jax.device_count() == 2  # conftest's XLA_FLAGS
  two = tmp_path / "two"
  codes, logs = two_processes([*base, *CASES["objnav", "none"][1], "--eval-episodes", "0", "--out", str(two)])
  assert codes == [0, 0], logs
  with np.load(out / "curves.npz") as a, np.load(two / "curves.npz") as b:
    assert a.files == b.files and a["ppo.episodes"].sum() > 0
    for k in a.files:
      np.testing.assert_allclose(b[k], a[k], rtol=1e-4, atol=1e-5, err_msg=k)
  assert (two / "summary.json").exists() and (two / "checkpoints").is_dir()


def test_done_bias_starts_the_done_logit_there():
  """--done-bias sets the fresh policy head's Done bias only (a fresh policy calls Done less often)."""
  spec = tiny_spec()
  cfg = tiny_config(done_bias=-3.0)
  net = make_net(cfg.network, cfg.priors, spec, len(ACTIONS), done_bias=cfg.done_bias)
  b = np.asarray(net.init(jax.random.key(0))["policy"]["b"])
  assert b[DONE] == -3.0 and not np.delete(b, DONE).any()
  plain = make_net(cfg.network, cfg.priors, spec, len(ACTIONS))
  assert not np.asarray(plain.init(jax.random.key(0))["policy"]["b"]).any()
