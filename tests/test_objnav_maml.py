"""text-MAML in the MJX houses: tests/test_cli.py's tiny run (from a PPO start, success on sight) adapts every
method from its own start; a network without Done; bad settings exit 2 with one line."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.algos.a2c_ppo import entropy
from jaxnav.envs.objnav import DONE, ObjectNav
from jaxnav.nn.actor_critic import Network, from_config
from jaxnav.spec import SpecError, default_spec
from jaxnav.tasks.objnav.checks import check_searchable
from jaxnav.tasks.objnav.config import MetaConfig
from jaxnav.tasks.objnav.maml import SCENARIOS
from jaxnav.tasks.objnav.trainer import without_done
from jaxnav.train import main as train_main


def test_a_network_without_done_never_calls_it_and_keeps_finite_gradients():
  """without_done masks the Done logit in apply and unroll: probability 0, the other actions' logits unchanged,
  and the entropy's gradient finite."""
  env = ObjectNav(default_spec())
  net = from_config(Network(hidden=8), env.spec, env.num_actions)
  masked = without_done(net)
  params = net.init(jax.random.key(0))
  one, _ = jax.jit(lambda k: env.reset(k, env.sample_params(k)))(jax.random.key(1))
  obs = jax.tree_util.tree_map(lambda x: jnp.stack([x] * 3), one)  # three steps of one episode
  prev = jnp.full(3, 4)
  plain, _ = net.unroll(params, net.initial_carry(()), obs, prev, jnp.zeros(3, bool))
  logits, _ = masked.unroll(params, net.initial_carry(()), obs, prev, jnp.zeros(3, bool))
  np.testing.assert_array_equal(np.delete(logits, DONE, -1), np.delete(plain, DONE, -1))
  assert float(jax.nn.softmax(logits)[..., DONE].max()) == 0.0
  _, step_logits, _ = masked.apply(params, net.initial_carry(()), jax.tree_util.tree_map(lambda x: x[0], obs), prev[0])
  _, plain_step, _ = net.apply(params, net.initial_carry(()), jax.tree_util.tree_map(lambda x: x[0], obs), prev[0])
  np.testing.assert_array_equal(np.delete(step_logits, DONE), np.delete(plain_step, DONE))
  assert float(jax.nn.softmax(step_logits)[DONE]) == 0.0
  grads = jax.grad(lambda p: entropy(masked.unroll(p, net.initial_carry(()), obs, prev, jnp.zeros(3, bool))[0]).sum())(
    params
  )
  assert all(bool(jnp.isfinite(g).all()) for g in jax.tree_util.tree_leaves(grads))


def test_run_adapts_every_method_from_its_own_start(trained):
  """no_adapt (α = 0) and finetune start from the same plain agent and score it on the same greedy episodes, so
  their first points agree in every scenario and no_adapt's curve stays there; every curve has U + 1 points
  (before each update, after the last)."""
  _, out = trained("objnav", "maml")
  with np.load(out / "curves.npz") as curves:
    setting = "auto"  # the tiny run's one setting
    for scenario in SCENARIOS:
      for field in ("success", "spl"):
        no_adapt, finetune = (curves[f"{setting}.{scenario}.{m}.{field}"] for m in ("no_adapt", "finetune"))
        np.testing.assert_array_equal(no_adapt[..., 0], finetune[..., 0])
        np.testing.assert_array_equal(no_adapt, np.broadcast_to(no_adapt[..., :1], no_adapt.shape))
      assert curves[f"{setting}.{scenario}.maml.success"].shape == (1, 2, 3)  # (seeds, tasks, updates 2 + 1)
      assert curves[f"{setting}.{scenario}.maml.validation_success"].shape == (1, 2, 3)  # where it stops
    assert (out / f"adaptation_{setting}.png").stat().st_size > 10_000
  assert (out / "start_curves.npz").exists()
  # α chosen on validation for finetune and maml, each seed's own; the episodes adaptation changed, per method
  summary = json.loads((out / "summary.json").read_text())[setting]
  for method in ("finetune", "maml"):
    assert summary["adapt_lr"][method]["chosen"][0] in (0.01, 0.1)
  assert summary["no_adapt"]["unseen_target"]["changed"] == 0.0  # α = 0: the same actions
  assert 0 <= summary["maml"]["unseen_target"]["stop_point"] <= 2


@pytest.mark.parametrize(
  "argv, message",
  [
    (["--grid-inner-lr", "0.1"], "come together"),
    (["--grid-inner-lr", "x", "--grid-outer-lr", "1", "--grid-iterations", "2"], "take numbers"),
    (["--outer-lr", "-1"], "--outer-lr must be positive"),
    (["--model-support", "nope"], "unknown rule set"),
    (["--iterations", "0"], "--iterations must be at least 1"),
    (["--success", "done,done"], "--success 'done'"),
    (["--success", "sight"], "--success 'sight'"),
    (["--pilot-gate", "0.3"], "needs --start-steps"),
    (["--min-moves", "500", "--houses", "2"], "whose task needs a search"),
    (["--hidden", "32"], "--start-from objnav_ppo: its network has --hidden 64; run with those flags"),
    (["--adapt-lrs", "0.1,x"], "--adapt-lrs takes numbers"),
    (["--held-out-targets", "spoon"], "--start-from objnav_ppo: it held out spoon,juice,socks,keys, not spoon"),
    (["--adapt-updates", "10", "--score-every", "3"], "--score-every 3 does not divide --adapt-updates 10"),
  ],
)
def test_maml_bad_settings_exit_2(argv, message, capsys, tmp_path):
  out = tmp_path / "never"
  with pytest.raises(SystemExit) as e:
    raise SystemExit(train_main(["--task", "objnav", "--meta", "maml", *argv, "--out", str(out)]))
  err = capsys.readouterr().err
  assert e.value.code == 2 and message in err and err.count("\n") == 1, err
  assert not out.exists()


def test_the_run_checks_its_own_houses_for_episodes_that_need_a_search():
  """The run repeats the flags' probe on the houses it drew: a scenario whose test houses hold no task that needs a
  search is one clear SpecError (its scores would sample from no task), the validation houses only with a grid."""
  cfg, spec = MetaConfig(), default_spec()
  m = cfg.maml.train_models + cfg.maml.unseen_models
  some, none = np.ones((m, 2, spec.num_targets), bool), np.zeros((m, 2, spec.num_targets), bool)
  check_searchable(cfg, spec, some, none)  # no grid: the validation houses are not scored
  with pytest.raises(SpecError, match="no task of unseen_target"):
    check_searchable(cfg, spec, none, some)


def test_a_test_task_needs_validation_episodes_to_stop_on():
  """With --adapt-stop validation, the test tasks are drawn only among those some validation house also holds as a
  search (one here: scene type 0, target 2); stopping after the last update, among all the test houses'."""
  from jaxnav.tasks.objnav import maml as om

  search, val = np.ones((2, 3, 4), bool), np.zeros((2, 3, 4), bool)
  val[0, 1, 2] = True
  test, validation = (om.Houses(None, None, None, jnp.asarray(x)) for x in (search, val))
  hosts = np.asarray(om.test_hosts(MetaConfig(adapt_stop="validation"), test, validation))
  assert hosts.shape == search.shape and np.argwhere(hosts.any(1)).tolist() == [[0, 2]]
  np.testing.assert_array_equal(om.test_hosts(MetaConfig(), test, validation), search)


def test_the_action_hash_tells_sequences_apart_and_ignores_dead_steps():
  from jaxnav.tasks.objnav import maml as om

  class Steps:  # the two fields actions_played reads, (n, H)
    def __init__(self, action, alive):
      self.action, self.alive = jnp.asarray(action), jnp.asarray(alive)

  alive = [[True, True, True, False]] * 3
  codes = om.actions_played(Steps([[0, 1, 2, 3], [0, 2, 1, 3], [0, 1, 2, 0]], alive))
  assert codes[0] != codes[1] and codes[0] == codes[2]  # another order differs; a step after the end does not count
  assert codes.dtype == jnp.uint32
