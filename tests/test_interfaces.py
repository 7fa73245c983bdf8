"""CLIs, the brax adapter, and what `import jaxnav` pulls in."""
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np


def run(*args):
  return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True)


def test_import_does_not_pull_flax_optax_brax():
  code = "import sys, jaxnav, jaxnav.envs, jaxnav.world; print(sorted(m for m in ('flax', 'optax', 'brax') if m in sys.modules))"
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
  assert out.returncode == 0 and out.stdout.strip().splitlines()[-1] == "[]"  # mujoco may print notes first


def test_scenes_render_and_export(tmp_path):
  png, xml = tmp_path / "map.png", tmp_path / "scene.xml"
  assert run("jaxnav.scenes", "render", "--seed", "5", "--out", str(png)).returncode == 0
  assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
  assert run("jaxnav.scenes", "export", "--seed", "5", "--out", str(xml)).returncode == 0
  model = mujoco.MjModel.from_xml_path(str(xml))
  data = mujoco.MjData(model)
  mujoco.mj_resetDataKeyframe(model, data, 0)
  mujoco.mj_step(model, data)  # MuJoCo C loads and simulates it
  assert np.isfinite(data.qpos).all() and model.ngeom > 50


def test_unwritable_output_exits_2(tmp_path):
  out = run("jaxnav.scenes", "render", "--out", str(tmp_path / "missing" / "map.png"))
  assert out.returncode == 2 and out.stderr.count("\n") == 1 and "does not exist" in out.stderr


def test_bench_env_json(tmp_path):
  out = run("jaxnav.bench", "env", "--json", "--batch", "8", "--steps", "2", "--pool", "8", "--c-envs", "2",
            "--c-steps", "3", "--rollout-steps", "5", "--repeats", "1", "--out", str(tmp_path))
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  for key in ("mjx_steps_per_s", "mujoco_c_steps_per_s", "ratio", "compile_s", "batch",
              "mujoco_c_rollout_steps_per_s"):
    assert key in result
  assert result["batch"] == 8 and result["mjx_steps_per_s"] > 0 and result["compile_s"] > 0
  assert json.loads((tmp_path / "env.json").read_text())["ratio"] == result["ratio"]


def test_bench_keys_json(tmp_path):
  out = run("jaxnav.bench", "keys", "--json", "--models", "1", "--inits", "2", "--episodes", "3", "--maps", "2",
            "--torch-loop-episodes", "1", "--torch-vmap-episodes", "1", "--repeats", "1", "--out", str(tmp_path))
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  assert result["agents"] == 2 and result["jaxnav_episodes_per_s"] > 0 and 0 < result["matmul_peak_fraction"]
  torch_columns = {"torch_loop_episodes_per_s", "torch_vmap_episodes_per_s", "ratio_loop", "ratio_vmap"}
  assert torch_columns <= set(result) or "not installed" in result["torch"]  # torch is a bench-only extra
  assert (tmp_path / "keys.json").exists()


def test_brax_training_wrappers_drive_env(env):
  from brax.envs.wrappers import training
  from jaxnav.wrappers.brax import BraxObjectNav
  benv = training.wrap(BraxObjectNav(env), episode_length=10, action_repeat=1)
  state = jax.jit(benv.reset)(jax.random.split(jax.random.PRNGKey(0), 3))  # brax expects raw uint32 keys
  assert state.obs.shape == (3, BraxObjectNav(env).observation_size)
  step = jax.jit(benv.step)
  for _ in range(3):
    state = step(state, jnp.tile(jnp.array([1.0, 0.0, 0.0, -1.0]), (3, 1)))
  assert state.reward.shape == (3,) and np.allclose(state.reward, -0.01)
  assert jnp.isfinite(state.obs).all()


def test_train_default_job_small(tmp_path):
  out = tmp_path / "run"
  res = run("jaxnav.train", "--task", "objnav", "--envs", "8", "--episodes", "8", "--chunk", "10", "--maps", "1",
            "--out", str(out))
  assert res.returncode == 0, res.stderr
  summary = json.loads((out / "summary.json").read_text())
  assert summary["episodes"] == 8 and 0.0 <= summary["success_mean"] <= 1.0 and summary["steps_mean"] >= 1
  assert (out / "house_0.png").exists() and str(out) in res.stdout
  again = run("jaxnav.train", "--task", "objnav", "--envs", "8", "--out", str(out))  # never clobbers a run
  assert again.returncode == 2 and "exists" in again.stderr and again.stderr.count("\n") == 1


def test_bad_flags_exit_2_with_one_line():
  """In real processes (the train CLI's other cases run in-process: tests/test_workflow.py)."""
  for args in (("jaxnav.train", "--bogus"), ("jaxnav.bench", "env", "--batch", "0"), ("jaxnav.scenes", "render")):
    res = run(*args)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, args
