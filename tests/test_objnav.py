"""The objnav study: GAE and the PPO/A2C losses against hand computations, a tiny house learnt end to end, one
compilation per chunk size, the CLIs on a tiny run (train, eval, bad input)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny import tiny_config, tiny_spec

from jaxnav import checkpoint
from jaxnav.algos import a2c_ppo as ac
from jaxnav.algos.on_policy import shard_local_minibatches
from jaxnav.eval import main as eval_main
from jaxnav.fit import fit
from jaxnav.splits import SPLITS
from jaxnav.tasks.objnav.trainer import make_trainer, training_tasks
from jaxnav.train import main as train_main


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


def test_ppo_minibatches_shuffle_within_each_device_block():
  """Every env once per epoch; each minibatch takes an equal share of every device's block of envs."""
  T, B, M, shards = 3, 16, 4, 2
  envs = jnp.broadcast_to(jnp.arange(B), (T, B))
  (mb,) = shard_local_minibatches(jax.random.key(0), (envs,), B, M, shards)  # (M, T, B/M)
  mb = np.asarray(mb)
  assert mb.shape == (M, T, B // M) and (mb == mb[:, :1]).all()  # whole sequences move together
  assert sorted(mb[:, 0].ravel()) == list(range(B))
  blocks = mb[:, 0] // (B // shards)  # (M, B/M) the block of each env
  assert (blocks.reshape(M, shards, -1) == np.arange(shards)[None, :, None]).all()
  assert not (mb[:, 0].ravel() == np.arange(B)).all()  # shuffled


@pytest.fixture(scope="module")
def tiny():
  spec, cfg = tiny_spec(), tiny_config()
  trainer = make_trainer(cfg, spec, "a2c")
  tasks = jax.jit(lambda: training_tasks(trainer, cfg))()
  return spec, cfg, trainer, tasks


def test_chunks_compile_once_per_size(tiny):
  """fit reuses one compiled program for every chunk of the same length: the trainer is traced once per size."""
  spec, cfg, trainer, tasks = tiny
  traces = []

  def run(state, n, tasks):
    traces.append(n)
    return trainer.run(state, n, tasks)

  state = jax.jit(trainer.init)(jax.random.key(1), tasks)
  curves = {k: np.full((cfg.seeds, 7), np.nan, np.float32) for k in ("success", "episodes")}

  def chunk(s, n, t):
    s, c = run(s, n, t)
    return s, {k: c[k] for k in curves}

  state, _ = fit(
    chunk,
    state,
    curves,
    total=7,
    chunk=2,
    checkpoint_every=100,
    save=lambda *a: None,
    log=lambda *a: None,
    args=(tasks,),
  )
  assert traces == [2, 1] and int(state.update) == 7  # chunks 2, 2, 2 and a last 1
  assert np.isfinite(curves["success"]).all()


def test_resumed_from_a_checkpoint_equals_uninterrupted(tiny, tmp_path):
  """The objnav state (LSTM carries, typed keys, the env batch) round-trips through a resumable checkpoint, and
  the chunks after it end bitwise where the uninterrupted run does (the pool is rebuilt, not saved)."""
  spec, cfg, trainer, tasks = tiny
  chunk = jax.jit(lambda s, t: trainer.run(s, 2, t))
  state = jax.jit(trainer.init)(jax.random.key(2), tasks)
  half, _ = chunk(state, tasks)
  straight, _ = chunk(half, tasks)
  path = checkpoint.save(tmp_path / "a2c.npz", {"state": jax.device_get(half)}, {"task": "objnav"})
  loaded, _ = checkpoint.load(path, {"state": jax.eval_shape(trainer.init, jax.random.key(2), tasks)})
  resumed, _ = chunk(jax.device_put(loaded["state"]), jax.jit(lambda: training_tasks(trainer, cfg))())
  for a, b in zip(jax.tree_util.tree_leaves(straight.params), jax.tree_util.tree_leaves(resumed.params)):
    np.testing.assert_array_equal(a, b)
  assert int(resumed.update) == 4


def test_bad_input_exits_2(tmp_path, capsys):
  keys_ckpt = tmp_path / "keys.npz"
  checkpoint.save(keys_ckpt, {"w": np.zeros(3)}, {"task": "keys"})
  for argv, message in (
    (["--task", "objnav", "--algo", "sarsa"], "--algo 'sarsa' is unknown"),
    (["--task", "objnav", "--agent", "gtn"], "--agent 'gtn' is unknown"),
    (["--task", "objnav", "--envs", "3", "--devices", "2"], "3 envs per seed does not divide evenly over 2"),
    (["--task", "objnav", "--envs", "0"], "--envs must be at least 1"),
    (["--task", "objnav", "--rollout", "-2"], "--rollout must be at least 1"),
    (["--task", "objnav", "--algo", "ppo", "--envs", "6", "--minibatches", "4"], "does not divide --envs 6"),
    (["--task", "objnav", "--pool", "2000000"], "must be at least --pool"),
    (["--task", "objnav", "--held-out-targets", "unicorn"], "'unicorn' is not a target"),
    (["--task", "objnav", "--lr", "0"], "--lr must be positive"),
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
  C twin's replay of the first episodes with the same outcomes (here one success, one failure), and the figures."""
  _, out = trained("objnav", "none")
  summary = json.loads((out / "summary.json").read_text())
  for agent in ("ppo", "ppo_sampled", "random"):
    for split in SPLITS:
      assert {"success", "success_ci", "spl", "spl_ci", "success_l5", "spl_l5"} <= set(summary[agent][split])
  twin = summary["c_twin"]["ppo"]
  assert twin["episodes"] == summary["run"]["seeds"] * 2
  assert twin["same_outcome"] == 1.0 and twin["c_success"] == twin["mjx_success"]  # the C twin plays them alike
  for png in ("curves.png", "trajectories.png"):
    assert (out / png).stat().st_size > 10_000, png
