"""SAVN in the MJX houses: the learned loss against a loop convolution, the meta-gradient of the inner loop against
finite differences (float64), the per-episode adaptation, and the CLI on a tiny run."""

import dataclasses
from functools import partial

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest
from tiny import tiny_config, tiny_spec

from jaxnav.nn.actor_critic import Network
from jaxnav.nn.learned_loss import learned_loss
from jaxnav.tasks.objnav import savn
from jaxnav.tasks.objnav.trainer import episodic_tasks, make_env, make_net


def conv1d_loop(x, w, b, dilation):
  """PyTorch's Conv1d(in, out, 2, dilation) by loops: x (in, F), w (2, out, in) -> (out, F − dilation)."""
  out = np.zeros((w.shape[1], x.shape[1] - dilation))
  for o in range(w.shape[1]):
    for i in range(out.shape[1]):
      out[o, i] = b[o] + sum(w[0, o, c] * x[c, i] + w[1, o, c] * x[c, i + dilation] for c in range(x.shape[0]))
  return out


def test_learned_loss_is_savns_temporal_convolution():
  layer = learned_loss(6)
  params = jax.tree_util.tree_map(np.asarray, layer.init(jax.random.key(0)))
  x = np.random.default_rng(0).normal(size=(6, 11))
  y = conv1d_loop(x, params["conv1"]["w"], params["conv1"]["b"], 1)
  y = np.where(y > 0, y, 0.01 * y)
  y = conv1d_loop(y, params["conv2"]["w"], params["conv2"]["b"], 2)
  assert y.shape == (1, 8)
  np.testing.assert_allclose(layer.apply(params, jnp.asarray(x, jnp.float32)), np.linalg.norm(y), rtol=1e-5)


@pytest.fixture(scope="module")
def tiny_savn():
  spec = tiny_spec()
  cfg = dataclasses.replace(tiny_config(), network=Network(hidden=4, class_dim=2))
  env = make_env(cfg.scenes, spec, 30)
  net = make_net(cfg.network, cfg.priors, spec, env.num_actions, "plain")
  tasks = jax.jit(lambda: episodic_tasks(env, cfg))()
  return spec, cfg, env, net, tasks


def played(env, net, tasks, adaptation, mode=1, n=3, key=0):
  """n episodes of the first pool tasks played with fresh parameters: (params, steps (n, H), adapted θ (n, ...))."""
  params = {"net": net.init(jax.random.key(1)), "loss": learned_loss(adaptation.every).init(jax.random.key(2))}
  pick = lambda x: x[:n]  # noqa: E731
  steps, theta = jax.jit(partial(savn.play, env, net, adaptation), static_argnums=7)(
    params["net"],
    params["loss"],
    jax.tree_util.tree_map(pick, tasks.pool.params),
    jax.tree_util.tree_map(pick, tasks.pool.obs),
    jax.tree_util.tree_map(pick, tasks.pool.state),
    jax.random.key(key),
    mode,
    30,
  )
  return params, steps, theta


def test_meta_gradient_of_the_inner_loop_matches_finite_differences(tiny_savn):
  """d(A2C loss of the adapted episode)/d(θ₀, φ) through four second-order inner steps, float64, along random
  directions; the first-order gradient differs (the second-order terms matter)."""
  spec, cfg, env, net, tasks = tiny_savn
  adaptation = savn.Adaptation(lr=0.5)
  params, steps, _ = played(env, net, tasks, adaptation)
  # every episode runs the whole horizon, so all four inner steps take part
  steps = steps._replace(alive=jnp.ones_like(steps.alive), done=jnp.zeros_like(steps.done).at[:, -1].set(True))
  with jax.enable_x64(True):
    to64 = lambda t: jax.tree_util.tree_map(  # noqa: E731
      lambda x: jnp.asarray(x, jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x, t
    )
    p64, s64 = to64(params), to64(steps)
    # the advantages are constants of the A2C loss: hold them at θ₀'s for the finite differences too
    critic = savn.replay(net, adaptation, p64["net"], p64["loss"], s64)[1]
    f = jax.jit(lambda p: savn.meta_loss(net, adaptation, p, s64, cfg.learning, critic)[0])
    grad = jax.grad(f)(p64)
    flat, unravel = jax.flatten_util.ravel_pytree(p64)
    g_flat = jax.flatten_util.ravel_pytree(grad)[0]
    rng = np.random.default_rng(0)
    for _ in range(4):
      d = rng.normal(size=flat.size)
      d /= np.linalg.norm(d)
      eps = 1e-5
      numeric = (f(unravel(flat + eps * d)) - f(unravel(flat - eps * d))) / (2 * eps)
      np.testing.assert_allclose(float(g_flat @ d), float(numeric), rtol=1e-5, atol=1e-9)
    loss_grad = jax.flatten_util.ravel_pytree(grad["loss"])[0]
    assert float(jnp.abs(loss_grad).max()) > 1e-6  # φ is learnt through the adaptation
    first = adaptation._replace(first_order=True)
    g1 = jax.grad(lambda p: savn.meta_loss(net, first, p, s64, cfg.learning, critic)[0])(p64)
    g1 = jax.flatten_util.ravel_pytree(g1)[0]
    assert float(jnp.abs(g1 - g_flat).max()) > 1e-4


def test_episodes_adapt_their_own_parameters_while_running(tiny_savn):
  """Each episode's θ moves by its own inner steps (different episodes, different θ); an episode that ended before
  its first segment did keeps θ₀, and without adaptations θ₀ stays one for the batch; the replay recomputes the
  played logits."""
  spec, cfg, env, net, tasks = tiny_savn
  adaptation = savn.Adaptation(lr=0.5)
  params, steps, theta = played(env, net, tasks, adaptation, mode=0)
  w0, w = params["net"]["mix"]["w"], np.asarray(theta["mix"]["w"])  # (in, h), (n, in, h)
  first_segment_alive = np.asarray(steps.alive[:, 5] & ~steps.done[:, 5])
  moved = np.abs(w - w0[None]).max((1, 2)) > 0
  np.testing.assert_array_equal(moved, first_segment_alive)
  if first_segment_alive.sum() >= 2:
    i, j = np.flatnonzero(first_segment_alive)[:2]
    assert np.abs(w[i] - w[j]).max() > 0
  _, _, same = played(env, net, tasks, savn.Adaptation(times=0))
  np.testing.assert_array_equal(np.asarray(same["mix"]["w"]), w0)  # one θ, shared by the batch
  logits, _ = savn.replay(net, adaptation, params["net"], params["loss"], steps)
  greedy = np.asarray(jnp.argmax(logits, -1))
  alive = np.asarray(steps.alive)
  np.testing.assert_array_equal(greedy[alive], np.asarray(steps.action)[alive])


def test_inner_steps_of_the_running_episodes_only_equal_the_whole_batch(tiny_savn):
  """adapt_going: the running episodes gathered into 2 slots give every episode the θ the whole batch's step gives
  (those that ended keep theirs); 3 running of 2 slots falls back to the batch; none running, θ as it was."""
  spec, cfg, env, net, tasks = tiny_savn
  adaptation = savn.Adaptation(lr=0.5)
  params, steps, _ = played(env, net, tasks, adaptation, n=4)
  seg = jax.tree_util.tree_map(lambda x: x[:, :6], steps)
  core = net.initial_carry((4,))
  scale = (1 + 0.05 * jnp.arange(4.0)).reshape(4, 1, 1)
  theta = jax.tree_util.tree_map(lambda p: p[None] * scale.reshape((4,) + (1,) * p.ndim), params["net"])  # own θs
  before = np.asarray(theta["mix"]["w"])
  for going in ([True, False, True, False], [True, True, True, False], [False] * 4):
    go = jnp.array(going)
    f = lambda buffer: jax.jit(  # noqa: E731
      lambda th: savn.adapt_going(net, adaptation, th, params["loss"], core, seg, go, buffer)
    )(theta)
    whole, few = f(4), f(2)
    for a, b in zip(jax.tree_util.tree_leaves(whole), jax.tree_util.tree_leaves(few)):
      np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7)
    w, ran = np.asarray(few["mix"]["w"]), np.array(going)
    np.testing.assert_array_equal(w[~ran], before[~ran])  # ended: θ kept
    assert not ran.any() or np.abs(w[ran] - before[ran]).max() > 0  # running: adapted


def test_changed_actions_needs_a_step_that_moves_the_greedy_action(tiny_savn):
  spec, cfg, env, net, tasks = tiny_savn
  params, steps, _ = played(env, net, tasks, savn.Adaptation(lr=0.5), mode=0)
  changed = lambda lr: np.asarray(  # noqa: E731
    savn.changed_actions(net, savn.Adaptation(lr=lr), params["net"], params["loss"], steps)
  )
  assert not changed(0.0).any()  # no step, the same greedy actions
  assert changed(1e4).any()  # a huge step moves some


def test_savn_meta_trains_from_a_ppo_start_and_reports_its_adaptation(trained):
  """tests/test_cli.py's tiny SAVN run (--start-steps): the plain network's PPO start trained first (its curves
  and timing), and each split's adapting scores carry the inner steps per episode and the share of episodes whose
  greedy actions adaptation changed, also in table.md; and the same θ₀ frozen, its claim."""
  import json

  _, out = trained("objnav", "savn")
  summary = json.loads((out / "summary.json").read_text())
  assert summary["run"]["start_plain"]["train_wall_s"] > 0
  assert (out / "start_curves.png").exists() and (out / "start_curves.npz").exists()
  for split in ("seen_scenes", "unseen_scenes", "unseen_targets"):
    score = summary["savn"][split]
    assert 0 <= score["inner_steps"] <= 4 and 0 <= score["changed"] <= 1
  assert "inner_steps" not in summary["random"]["unseen_scenes"]
  assert "Adaptation while navigating" in (out / "table.md").read_text()
  # the same θ₀ played with its inner steps off, over the same episodes: the adaptation's own effect, paired
  assert "inner_steps" not in summary["savn_frozen"]["unseen_scenes"]
  claim = {(r["claim"], r["policy"]): r for r in summary["claims"]}["savn_sampled > savn_frozen_sampled", "sampled"]
  assert claim["split"] == "unseen_scenes" and claim["unseen_scenes"]["success"]["goal"] == 0.05


@pytest.mark.parametrize(
  "argv, message",
  [
    (["--agent", "gtn_savnx"], "--agent 'gtn_savnx' is unknown"),
    (["--agent", "savn,savn"], "each run once"),
    (["--core", "ff"], "reads the LSTM's hidden state"),
    (["--train-horizon", "10"], "--train-horizon 10 is shorter than --adaptations 4 x --adapt-every 6"),
    (["--inner-lr", "0"], "--inner-lr must be positive"),
    (["--episodes", "0"], "--episodes must be at least 1"),
    (["--pilot-gate", "0.3"], "--pilot-gate gates the plain network's PPO start: it needs --start-steps > 0"),
    (["--start-steps", "100", "--start-envs", "6"], "--minibatches 4 does not divide --envs 6"),
    (["--agent", "a2c,gcn_input"], "--agent gcn_input needs --start-steps > 0 (its own PPO start) or --start-from"),
    (["--target", "word"], "--start-from objnav_ppo: its network has --target cosine; run with those flags"),
    (["--start-from", "/nonexistent/run"], "/nonexistent/run"),
  ],
)
def test_savn_bad_settings_exit_2(argv, message, capsys, tmp_path):
  from jaxnav.train import main as train_main

  out = tmp_path / "never"
  with pytest.raises(SystemExit) as e:
    raise SystemExit(train_main(["--task", "objnav", "--meta", "savn", *argv, "--out", str(out)]))
  err = capsys.readouterr().err
  assert e.value.code == 2 and message in err and err.count("\n") == 1, err
  assert not out.exists()


def test_eval_refuses_a_foreign_checkpoint(tmp_path, capsys):
  from jaxnav import checkpoint
  from jaxnav.eval import main as eval_main

  path = checkpoint.save(tmp_path / "a2c.npz", {"w": np.zeros(3)}, {"task": "objnav"})
  assert eval_main(["--task", "objnav", "--meta", "savn", "--checkpoint", str(path), "--out", str(tmp_path / "e")]) == 2
  assert "not objnav --meta savn" in capsys.readouterr().err


def test_the_meta_learners_start_from_the_packaged_agent_every_seed_alike():
  """--start-from objnav_ppo (the default): the packaged run's plain network, copied to each seed."""
  from jaxnav.spec import default_spec
  from jaxnav.splits import HELD_OUT_TARGETS
  from jaxnav.tasks.objnav.run import load, loaded_start, start_path

  spec = default_spec()
  start = loaded_start("objnav_ppo", spec, Network(), HELD_OUT_TARGETS, 3)
  _, trained, _ = load(start_path("objnav_ppo"), spec)
  ((agent, params),) = trained.values()
  assert agent == "plain"
  for mine, theirs in zip(jax.tree_util.tree_leaves(start), jax.tree_util.tree_leaves(params)):
    assert mine.shape == (3,) + theirs.shape[1:] and (mine == np.asarray(theirs)[:1]).all()
