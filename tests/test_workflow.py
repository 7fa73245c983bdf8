"""The research loop on a tiny keys study: outputs and logs, evaluation of a run, interrupt + resume (bitwise),
the NaN guard, sharded == single-device, atomic checkpoints under a kill, and the exit-2 error cases."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny import KEYS_FULL, KEYS_TINY

from jaxnav import checkpoint
from jaxnav import eval as jaxnav_eval
from jaxnav.progress import RunLog
from jaxnav.tasks.keys.config import KeysConfig, Splits
from jaxnav.tasks.keys.run import train_variant
from jaxnav.train import main
from jaxnav.workflow import Job, RunConfig, recorded, resumed_defaults, run_dir

TINY, FULL = ["--task", "keys", *KEYS_TINY], ["--task", "keys", *KEYS_FULL]


def arrays(path):
  with np.load(path) as data:
    return {k: data[k] for k in data.files}


def same_arrays(a, b) -> bool:
  a, b = arrays(a), arrays(b)
  return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a if k != "header")


def assert_losses_agree(a, b):
  """Two runs' loss curves (agents, updates) that differ only by rounding. The programs differ (another batch per
  device), so last-bit differences enter; Adam's sign-like first steps make them ~lr-sized in the parameters, and
  an episode that sampled an unlikely action can magnify one loss (0.107 of 120 seen here): all but 5 % agree to
  0.01."""
  diff = np.abs(np.asarray(a) - np.asarray(b))
  assert np.quantile(diff, 0.95) < 0.01, diff


def metrics(run):
  """{(run name, update): record without its timing} of DIR/metrics.jsonl."""
  records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
  return {(r["run"], r["update"]): {k: v for k, v in r.items() if k not in ("time", "updates_per_s")} for r in records}


def exit_code(argv, capsys) -> tuple[int, str]:
  """(exit status, stderr) of jaxnav.train in-process: argparse exits, bad settings return 2."""
  try:
    code = main(argv)
  except SystemExit as e:
    code = e.code
  return code, capsys.readouterr().err


@pytest.fixture(scope="module")
def run(trained):
  """One uninterrupted run, both variants, with TensorBoard events (FULL; tests/test_cli.py re-scores it)."""
  return trained("keys", "none")[1]


def test_run_writes_outputs_logs_and_checkpoints(run):
  summary = json.loads((run / "summary.json").read_text())
  assert 0 < summary["unseen_targets"]["random"]["success_mean"] < 1 and summary["run"]["agents"] == 4
  assert "gcn_pretrained" in summary["unseen_envs"] and 0 < summary["random_analytic"]["unseen_envs"] < 1
  assert set(summary["embodied"]) == {"random", "oracle", "gcn", "gcn_pretrained"}
  assert summary["embodied"]["oracle"]["success_mean"] == 1.0
  assert "| unseen_envs | gcn |" in (run / "table.md").read_text()
  for png in ("curves.png", "pretraining.png", "classwise.png"):
    assert (run / png).stat().st_size > 10_000
  config = json.loads((run / "config.json").read_text())
  assert config["train_episodes"] == 60 and config["resolved"]["entropy"] == 0.3  # flags + per-study defaults
  assert sorted(u for name, u in metrics(run) if name == "gcn") == [5, 10, 15, 20, 25, 30]
  assert all(0 <= r["success"] <= 1 and np.isfinite(r["loss"]) for r in metrics(run).values())
  assert list((run / "tensorboard").glob("events.out.tfevents.*"))
  assert checkpoint.read_meta(run / "resume" / "gcn.npz")["update"] == 30
  assert any(Path(os.environ["JAXNAV_COMPILE_CACHE"]).iterdir())  # the compilation cache is on by default


def test_proxy_pretraining_starts_learning_ahead(run):
  """The keys paper's claim, at a small scale: pre-trained agents succeed more in their first REINFORCE updates."""
  curves = arrays(run / "curves.npz")
  assert curves["gcn_pretrained.success"][:, :10].mean() > curves["gcn.success"][:, :10].mean() + 0.1


def test_eval_refuses_foreign_missing_and_corrupt_checkpoints(run, tmp_path, capsys):
  """(A run's own checkpoints reproduce its summary: tests/test_cli.py.)"""
  checkpoint.save(tmp_path / "objnav.npz", {"w": np.zeros(3)}, {"task": "objnav"})
  (tmp_path / "empty").mkdir()
  (tmp_path / "corrupt.npz").write_bytes((run / "checkpoints" / "gcn.npz").read_bytes()[:2000])
  for bad, message in (
    (tmp_path / "objnav.npz", "not keys"),
    (tmp_path / "empty", "no checkpoints"),
    (tmp_path / "missing", "no such checkpoint"),
    (tmp_path / "corrupt.npz", "not a readable"),
  ):
    code = jaxnav_eval.main(["--task", "keys", "--checkpoint", str(bad), "--out", str(tmp_path / "never")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1, err
  assert not (tmp_path / "never").exists()


def test_interrupted_then_resumed_run_is_bitwise_identical(run, tmp_path, interrupted):
  """SIGINT while the first variant compiles: it stops after its first chunk with a checkpoint (exit 130);
  --resume finishes both variants exactly as the uninterrupted run did."""
  part = tmp_path / "part"
  code, err = interrupted([*FULL, "--out", str(part)], "[gcn]")
  assert code == 128 + signal.SIGINT, err
  assert "--resume" in err and checkpoint.read_meta(part / "resume" / "gcn.npz")["update"] == 5
  assert not (part / "summary.json").exists()

  assert main(["--resume", str(part), "--tensorboard"]) == 0
  for name in ("gcn", "gcn_pretrained"):
    assert same_arrays(run / "checkpoints" / f"{name}.npz", part / "checkpoints" / f"{name}.npz")
  assert same_arrays(run / "curves.npz", part / "curves.npz")
  drop_run = lambda d: {k: v for k, v in json.loads((d / "summary.json").read_text()).items() if k != "run"}
  assert drop_run(run) == drop_run(part)
  assert metrics(run) == metrics(part)  # update 5 from the first process, the rest after resuming


def test_resume_refuses_another_config(run, tmp_path, capsys):
  code, err = exit_code(["--resume", str(run), "--lr", "0.5"], capsys)
  assert code == 2 and "--lr 0.5 differs" in err and err.count("\n") == 1
  foreign = tmp_path / "foreign"
  (foreign / "resume").mkdir(parents=True)
  config = json.loads((run / "config.json").read_text())
  (foreign / "config.json").write_text(json.dumps({**config, "lr": 0.5}))
  shutil.copy(run / "resume" / "gcn.npz", foreign / "resume" / "gcn.npz")
  code, err = exit_code(["--resume", str(foreign)], capsys)
  assert code == 2 and "written by a different run (differs in lr)" in err and err.count("\n") == 1
  code, err = exit_code(["--resume", str(tmp_path / "nowhere")], capsys)
  assert code == 2 and "no config.json" in err and err.count("\n") == 1


def test_nan_guard_stops_with_the_update_and_keeps_the_last_good_checkpoint(tmp_path, capsys):
  out = tmp_path / "diverged"
  code, err = exit_code(
    TINY + ["--pretrain-steps", "0", "--embodied-episodes", "0", "--lr", "1e30", "--out", str(out)], capsys
  )
  assert code == 3 and "non-finite loss at update 2 of 30" in err and err.count("\n") == 1, err
  meta = checkpoint.read_meta(out / "resume" / "gcn.npz")
  assert meta["update"] == 0 and not (out / "summary.json").exists()


def test_sharded_over_two_devices_equals_single_device(run, spec, tmp_path):
  """The training path of `--devices 2` against the one-device run: the same episodes and losses to float
  tolerance."""
  assert jax.device_count() == 2  # conftest's XLA_FLAGS
  cfg = KeysConfig(models=2, inits=2, train_episodes=60, splits=Splits(houses=16))  # TINY's
  log = RunLog(tmp_path)
  run_cfg = RunConfig(devices=2, log_every=5)
  k_train, _ = jax.random.split(jax.random.key(run_cfg.seed))  # as jaxnav.train
  job = Job("keys", run_cfg, spec, tmp_path, log, stop=[])
  params, houses, curves, _ = train_variant(cfg, job, "gcn", False, k_train)
  log.close()
  assert len(params["theta_t"].sharding.device_set) == 2
  single = arrays(run / "curves.npz")
  np.testing.assert_array_equal(single["gcn.success"], curves["success"])
  np.testing.assert_array_equal(single["gcn.loss"][:, 0], curves["loss"][:, 0])  # same init, same first loss
  assert_losses_agree(single["gcn.loss"], curves["loss"])
  trained, _ = checkpoint.load(run / "checkpoints" / "gcn.npz", {"params": params, "houses": houses})
  for a, b in zip(jax.tree_util.tree_leaves(trained["params"]), jax.tree_util.tree_leaves(params)):
    np.testing.assert_allclose(a, b, atol=cfg.lr * cfg.updates)


def test_two_processes_train_like_one(run, tmp_path, two_processes):
  """jax.distributed over two local processes (one CPU device each, Gloo collectives), the agents sharded over
  both: the same episodes as the one-process run; process 0 writes the run, process 1 nothing."""
  out = tmp_path / "two-hosts"
  argv = [*TINY, "--pretrain-steps", "0", "--eval-episodes", "0", "--devices", "2", "--out", str(out)]
  codes, logs = two_processes(argv)
  assert codes == [0, 0], logs
  assert "process 1: training done" in logs[1]
  single, two = arrays(run / "curves.npz"), arrays(out / "curves.npz")
  np.testing.assert_array_equal(single["gcn.success"], two["gcn.success"])
  assert_losses_agree(single["gcn.loss"], two["gcn.loss"])
  assert json.loads((out / "summary.json").read_text())["run"]["agents"] == 4  # train only: --eval-episodes 0
  assert not (out / "table.md").exists() and checkpoint.read_meta(out / "checkpoints" / "gcn.npz")["policy"] == "gcn"


def test_checkpoint_survives_a_kill_while_saving(tmp_path):
  """SIGKILL in the middle of writing a 400 MB checkpoint over an older one: the older one still loads."""
  path = tmp_path / "c.npz"
  old = {"w": np.arange(10, dtype=np.float32)}
  checkpoint.save(path, old, {"n": 1})
  code = (
    f"import numpy as np; from jaxnav import checkpoint\n"
    f"checkpoint.save({str(path)!r}, {{'w': np.ones(100_000_000, np.float32)}}, {{'n': 2}})\n"
  )
  child = subprocess.Popen([sys.executable, "-c", code])
  tmp = path.with_name(path.name + ".tmp")
  deadline = time.time() + 60
  while not (tmp.exists() and tmp.stat().st_size > 1_000_000) and time.time() < deadline and child.poll() is None:
    time.sleep(0.01)
  child.kill()
  child.wait()
  assert tmp.exists(), "the save finished before it could be killed"
  tree, meta = checkpoint.load(path, old)
  np.testing.assert_array_equal(tree["w"], old["w"])
  assert meta == {"n": 1}


@pytest.mark.parametrize(
  "argv, message",
  [
    (["--task", "pointnav"], "--task 'pointnav' is unknown"),
    (["--agent", "ppo"], "--agent 'ppo' is unknown"),
    (["--lr-schedule", "cosine"], "unrecognized arguments"),
    (["--models", "-1"], "--models must be at least 1"),
    (["--models", "1", "--inits", "3", "--devices", "2"], "3 agents does not divide evenly over 2"),
    (["--task", "objnav", "--envs", "-3"], "--envs must be at least 1"),
    (["--envs", "8"], "unrecognized arguments"),  # an objnav flag is not a keys flag
    (["--agent", "gcnn"], "--agent 'gcnn' is unknown"),
    (["--held-out-targets", "40"], "'40' is not a target"),
    (["--lr", "-1"], "--lr must be positive"),
    (["--num-processes", "2", "--process-id", "2"], "--process-id 2 must be within"),
    (["--devices", "4"], "only 2 devices available"),
    (["--log-every", "0"], "--log-every must be at least 1"),
    (["--tensorboard", "--task", "keys", "--held-out-targets", "unicorn"], "'unicorn' is not a target"),
    (["--config", "{tmp}/missing.toml"], "no such file"),
    (["--config", "{tmp}/bad.toml"], "not valid TOML"),
    (["--out", "{tmp}/file/run"], "Not a directory"),
    (["--out", "{tmp}/busy"], "exists and is not empty"),
  ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
  (tmp_path / "bad.toml").write_text("models = \n")
  (tmp_path / "file").write_text("")
  (tmp_path / "busy").mkdir()
  (tmp_path / "busy" / "keep.txt").write_text("results")
  argv = [a.format(tmp=tmp_path) for a in argv]
  argv = argv if {"--task", "--config"} & set(argv) else ["--task", "keys", *argv]  # the keys task's flags
  code, err = exit_code(argv + ([] if "--out" in argv else ["--out", str(tmp_path / "never")]), capsys)
  assert code == 2 and message in err and err.count("\n") == 1 and "Traceback" not in err, err
  assert not (tmp_path / "never").exists() and (tmp_path / "busy" / "keep.txt").read_text() == "results"


def test_a_run_saved_before_a_setting_existed_resumes_as_it_ran():
  """A config.json and a checkpoint written before --shuffle-blocks: the resumed run shuffles as the old one did
  (within each of its --devices' envs), and the checkpoint's config reads as the current one's; the same for the
  meta-learners' starts."""
  saved = {"task": "objnav", "devices": 2, "lr": 5e-4, "agent": "actor_critic", "out": "runs/old"}
  defaults = resumed_defaults(saved, {"lr", "agent", "shuffle_blocks", "out"}, owns_agent=True)
  assert defaults == {"lr": 5e-4, "agent": "a2c", "shuffle_blocks": 2}  # out is run control: a flag may move it
  # a meta-learner made before --start-from and --start-anneal started fresh (or from its own constant-lr PPO)
  meta = resumed_defaults({"task": "objnav", "meta": "savn"}, {"start_from", "start_anneal"}, owns_agent=True)
  assert meta == {"start_from": "", "start_anneal": False}
  old = {"learning": {"lr": 5e-4}, "seeds": 1}
  now = {"learning": {"lr": 5e-4, "shuffle_blocks": 2}, "seeds": 1}
  assert recorded(old, now) == now and recorded({**old, "seeds": 2}, now)["seeds"] == 2  # what it records stays


def test_a_run_without_resume_never_continues_an_earlier_runs_checkpoints(tmp_path):
  """--overwrite into a directory an earlier run left resume/ checkpoints and its metrics log in: they are dropped
  (a fresh run with other settings would otherwise continue from them, or log after them); --resume keeps them;
  the results beside them stay."""
  for resume, kept in (("", False), (str(tmp_path), True)):
    (tmp_path / "resume").mkdir(exist_ok=True)
    (tmp_path / "resume" / "a2c.npz").write_text("an earlier run's")
    (tmp_path / "metrics.jsonl").write_text("{}\n")
    (tmp_path / "table.md").write_text("results")
    assert run_dir(str(tmp_path), "x", overwrite=True, resume=resume) == tmp_path
    assert (tmp_path / "resume" / "a2c.npz").exists() == kept == (tmp_path / "metrics.jsonl").exists()
    assert (tmp_path / "table.md").exists()


def test_matmuls_are_exact_float32_on_an_accelerator_and_cpu_programs_stay_as_they_are():
  """The CLIs' precision setting: a GPU's TF32 default is turned off (the physics is compared with MuJoCo C), a CPU's
  programs are left as they were compiled before (same cache keys, same results)."""
  from jaxnav import devices

  before = jax.config.jax_default_matmul_precision
  try:
    devices.exact_matmuls("cpu")
    assert jax.config.jax_default_matmul_precision == before
    devices.exact_matmuls("gpu")
    assert jax.config.jax_default_matmul_precision == "highest"
  finally:
    jax.config.update("jax_default_matmul_precision", before)


def test_seeds_in_turn_train_as_the_vmapped_seeds_do():
  """fit.seed_updates with `in_turn` (lax.map over the seeds, the on-policy trainer's path on a one-device CPU)
  gives the vmap's states and curves: per-seed state fields and per-seed args mapped, shared ones passed whole."""
  from jaxnav.fit import LearnerState, seed_updates

  def update(st, scale, offset):  # per-seed scale (S,), shared offset ()
    k, sub = jax.random.split(st.key)
    w = st.params["w"] * scale + offset + jax.random.normal(sub, st.params["w"].shape)
    return st._replace(params={"w": w}, opt_state={"m": st.opt_state["m"] + w}, key=k), {"norm": jnp.sum(w**2)}

  S = 3
  state = LearnerState({"w": jnp.ones((S, 4))}, {"m": jnp.zeros((S, 4))}, jax.random.split(jax.random.key(0), S), 0)
  args, axes = (jnp.array([0.5, 1.0, 1.5]), jnp.float32(0.1)), (0, None)
  vmapped = seed_updates(update, state, 5, args, axes)
  in_turn = seed_updates(update, state, 5, args, axes, in_turn=True)
  assert in_turn[0].update == vmapped[0].update == 5
  for a, b in zip(
    jax.tree_util.tree_leaves((vmapped[0].params, vmapped[0].opt_state, vmapped[1])),
    jax.tree_util.tree_leaves((in_turn[0].params, in_turn[0].opt_state, in_turn[1])),
  ):
    np.testing.assert_allclose(a, b, rtol=1e-6)
  assert vmapped[1]["norm"].shape == in_turn[1]["norm"].shape == (S, 5)
  np.testing.assert_array_equal(jax.random.key_data(vmapped[0].key), jax.random.key_data(in_turn[0].key))
  with pytest.raises(ValueError, match="in_turn"):
    seed_updates(update, state, 1, args, axes, axis_name="seeds", in_turn=True)
