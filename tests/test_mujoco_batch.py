"""The env bench's MuJoCo 4 peer (`mujoco.batch.Batch`) plays what the MuJoCo C twin plays, env for env."""

import jax
import numpy as np

from jaxnav.bench.mujoco_batch import BatchObjectNav
from jaxnav.envs.objnav import DONE
from jaxnav.mujoco_c import batch_observation, export_scene, lean_envs

POSE_TOL = 1e-9  # metres / radians: the same mj_step in float64; only the controller's numpy-vs-math rounding


def test_batch_peer_matches_the_c_twin_over_episodes(env):
  """Five houses, 150 steps of random actions (Done 1 time in 20, never in the last house: truncated at 100 steps):
  every step gives the C twin's poses, observations, visibility, rewards and terminations, finished episodes
  restarted alike."""
  n, steps = 5, 150
  params = jax.jit(jax.vmap(env.sample_params))(jax.random.split(jax.random.key(5), n))
  host = jax.tree_util.tree_map(np.asarray, params)
  scenes = [export_scene(env.spec, host, i) for i in range(n)]
  peer = BatchObjectNav(env.spec, scenes, nthread=2)
  twin_obs = batch_observation(env.spec, n)
  twins = lean_envs(env.spec, scenes, twin_obs)
  for twin in twins:
    twin.restart()
  rng = np.random.default_rng(0)
  actions = np.where(rng.random((steps, n)) < 0.05, DONE, rng.integers(0, DONE, (steps, n)))
  actions[:, -1] = np.minimum(actions[:, -1], DONE - 1)  # the last house never calls Done: truncated at 100 steps
  ended, truncations, seen = 0, 0, 0
  for t, a in enumerate(actions):
    c_reward, c_done = np.zeros(n), np.zeros(n, bool)
    for i, (twin, action) in enumerate(zip(twins, a.tolist())):  # mujoco_c.lean_rollout's step
      c_reward[i], terminated, truncated, _ = twin.transition(action)
      c_done[i] = terminated or truncated
      twin.restart() if c_done[i] else twin.observe()
    visible = [w._visible for w in twins]  # what the next Done is judged on
    seen += sum(visible)
    reward, done = peer.step(a)
    ended, truncations = ended + (done & (a == DONE)).sum(), truncations + (done & (a != DONE)).sum()
    np.testing.assert_array_equal(peer.visible, visible, err_msg=f"step {t}")
    np.testing.assert_allclose(peer.qpos, [w.scene.data.qpos for w in twins], atol=POSE_TOL, err_msg=f"step {t}")
    np.testing.assert_array_equal(done, c_done, err_msg=f"step {t}")
    np.testing.assert_allclose(reward, c_reward, atol=1e-12, err_msg=f"step {t}")
    for key in twin_obs:
      np.testing.assert_allclose(peer.obs[key], twin_obs[key], atol=1e-9, err_msg=f"{key}, step {t}")
  assert ended >= n - 1 and truncations >= 1  # episodes ended by Done and by truncation were restarted
  assert seen > 0  # and targets came into view
