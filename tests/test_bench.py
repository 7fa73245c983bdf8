"""The benchmark commands run on tiny budgets and write their JSON (timings are measured by the benches, never
asserted here)."""

import json
import subprocess
import sys

import pytest


def run(*args):
  return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True)


@pytest.mark.slow
def test_bench_env_json(tmp_path):
  """Every side's rate in the JSON; with no --out nothing is written (committed results are never overwritten)."""
  out = subprocess.run(
    [
      sys.executable,
      "-m",
      "jaxnav.bench",
      "env",
      "--json",
      "--batch",
      "8",
      "--steps",
      "2",
      "--pool",
      "8",
      "--c-envs",
      "2",
      "--c-steps",
      "3",
      "--rollout-steps",
      "5",
      "--repeats",
      "1",
      "--devices",
      "2",
      "--c-processes",
      "2",
      "--batch-rows",
      "4,32",
    ],
    capture_output=True,
    text=True,
    cwd=tmp_path,
  )
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  rows = result["batch_rows"]  # each about --batch x --steps env steps, at least one step per env
  assert [(r["batch"], r["steps"]) for r in rows] == [(4, 4), (32, 1)]
  assert all(r["physics_steps_per_s"] > 0 for r in rows)
  assert result["platform"]["backend"] == "cpu" and result["platform"]["devices"] == 2
  for key in (
    "mjx_steps_per_s",
    "mujoco_c_steps_per_s",
    "mujoco_c_best_steps_per_s",
    "ratio",
    "ratio_best",
    "compile_s",
    "batch",
    "mjx_scan_steps_per_s",
    "mujoco_batch_steps_per_s",
    "ratio_batch",
    "mujoco_c_rollout_steps_per_s",
  ):
    assert result[key] > 0, key
  assert result["batch"] == 8 and result["devices"] == result["mujoco_c_best_processes"] == 2
  assert all(len(r) == 1 for r in result["rates"].values())
  assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_bench_collider_json(tmp_path):
  """Both colliders timed and each compared with MuJoCo C over whole episodes."""
  out = run(
    "jaxnav.bench", "collider", "--json", "--batch", "8", "--pool", "8", "--steps", "2", "--episodes", "2",
    "--repeats", "1", "--devices", "1", "--out", str(tmp_path),
  )  # fmt: skip
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  assert result["analytic_steps_per_s"] > 0 and result["general_steps_per_s"] > 0 and result["speedup"] > 0
  for variant in ("analytic", "general"):
    assert len(result["c_deviation_per_episode"][variant]) == 2
    assert result["c_deviation_worst"][variant] < 1e-3  # tests/test_world.py's PHYSICS_TOL
  assert [p.name for p in tmp_path.iterdir()] == ["collider_1dev.json"]  # another device count than the default


def test_bench_keys_json(tmp_path):
  out = run(
    "jaxnav.bench",
    "keys",
    "--json",
    "--models",
    "1",
    "--inits",
    "2",
    "--episodes",
    "3",
    "--maps",
    "2",
    "--torch-loop-episodes",
    "1",
    "--torch-vmap-episodes",
    "1",
    "--repeats",
    "1",
    "--out",
    str(tmp_path),
  )
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  assert result["agents"] == 2 and result["jaxnav_episodes_per_s"] > 0 and 0 < result["matmul_peak_fraction"]
  torch_columns = {"torch_loop_episodes_per_s", "torch_vmap_episodes_per_s", "ratio_loop", "ratio_vmap"}
  assert torch_columns <= set(result) or "not installed" in result["torch"]  # torch is a bench-only extra
  assert (tmp_path / "keys.json").exists()


def test_bench_bad_flags_exit_2_with_one_line():
  res = run("jaxnav.bench", "env", "--batch", "0")
  assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr


@pytest.mark.parametrize(
  "argv, key",
  [
    (("maml-sinusoid", "--iterations", "20", "--eval-tasks", "10"), "maml_mse"),
    pytest.param(
      (
        "maml",
        "--meta-batches",
        "1,2",
        "--trajectories",
        "2",
        "--grid-alpha",
        "0.5",
        "--grid-beta",
        "0.001",
        "--grid-n",
        "2",
        "--grid-meta-batch",
        "2",
        "--grid-val-tasks",
        "2",
        "--repeats",
        "1",
      ),
      "grid",
      marks=pytest.mark.slow,
    ),
    pytest.param(
      ("devices", "--models", "1", "--inits", "2", "--chunk", "2", "--repeats", "1", "--rounds", "1"),
      "ratio",
      marks=pytest.mark.slow,
    ),
    pytest.param(
      ("objnav", "--batch", "8", "--rollout", "4", "--updates", "1", "--rounds", "1", "--pool", "8", "--devices", "2"),
      "ratio_torch_lstm",
      marks=pytest.mark.slow,
    ),
    (
      ("roomnav", "--episodes", "64", "--numpy-episodes", "8", "--processes", "2", "--horizon", "300", "--rounds", "1"),
      "ratio_numba",
    ),
  ],
)
def test_every_other_bench_command_runs(argv, key, tmp_path):
  out = run("jaxnav.bench", *argv, "--json", "--out", str(tmp_path))
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  assert key in result and list(tmp_path.glob("*.json"))


@pytest.mark.slow
def test_bench_graph_agents_json(tmp_path):
  """Each agent's rate and overhead, the GTN layer's rate (and the PyTorch GTN's where torch is installed)."""
  out = run(
    "jaxnav.bench",
    "graph-agents",
    "--json",
    "--agents",
    "a2c,mgrl_graph_only",
    "--batch",
    "4",
    "--rollout",
    "2",
    "--updates",
    "1",
    "--seeds",
    "1",
    "--rounds",
    "1",
    "--gtn-repeats",
    "1",
    "--pool",
    "4",
    "--devices",
    "1",
    "--out",
    str(tmp_path),
  )
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  assert result["steps_per_s"]["plain"] > 0 and result["overhead_mgrl_graph_only"] > 0
  assert result["gtn_samples"] == 8 and result["gtn_jaxnav_samples_per_s"] > 0
  assert result.get("ratio_gtn_torch", 0) > 0 or "not installed" in result["torch"]
  assert (tmp_path / "graph_agents_1dev.json").exists()
  bad = run("jaxnav.bench", "graph-agents", "--agents", "gcn_input")
  assert bad.returncode == 2 and "--agents must name plain" in bad.stderr


@pytest.mark.slow
def test_bench_savn_json(tmp_path):
  """jaxnav's meta-training episodes/s, and the two PyTorch peers' where torch is installed; bad batch split."""
  out = run(
    "jaxnav.bench",
    "savn",
    "--json",
    "--batch",
    "2",
    "--horizon",
    "24",
    "--short-horizon",
    "24",
    "--updates",
    "1",
    "--rounds",
    "1",
    "--torch-loop-episodes",
    "1",
    "--torch-processes",
    "2",
    "--pool",
    "4",
    "--out",
    str(tmp_path),
  )
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  assert result["jaxnav_episodes_per_s"] > 0 and result["adaptations"] == 4
  assert (result.get("ratio_loop", 0) > 0 and result.get("ratio_vmap", 0) > 0) or "not installed" in result["torch"]
  fresh = result["fresh_start"]
  assert fresh["jaxnav_episodes_per_s"] > 0 and fresh["done_bias"] == 0.0
  if "ratio_loop" in result:  # the Done bias makes the study's episodes outlast a fresh network's on every side
    lengths, short = result["mean_episode_steps"], fresh["mean_episode_steps"]
    assert all(min(lengths[k]) > max(short[k]) for k in ("jaxnav", "torch_loop", "torch_vmap")), (lengths, short)
  assert (tmp_path / "savn.json").exists()
  bad = run("jaxnav.bench", "savn", "--batch", "3", "--torch-processes", "2")
  assert bad.returncode == 2 and "does not split evenly" in bad.stderr
  bad = run("jaxnav.bench", "savn", "--short-horizon", "12")
  assert bad.returncode == 2 and "--short-horizon 12 is shorter than 4 adaptations every 6 steps" in bad.stderr
