"""The SAVN bench's PyTorch peer computes what jaxnav computes: the same recorded episodes and parameters give the
same meta-loss and the same meta-gradients of θ₀ and φ through the adapted episodes."""

import dataclasses

import jax
import jax.flatten_util
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from tiny import tiny_config, tiny_spec  # noqa: E402

from jaxnav.bench import torch_savn  # noqa: E402
from jaxnav.nn.actor_critic import Network  # noqa: E402
from jaxnav.nn.learned_loss import learned_loss  # noqa: E402
from jaxnav.tasks.objnav import savn  # noqa: E402
from jaxnav.tasks.objnav.trainer import episodic_tasks, make_env, make_net  # noqa: E402


def test_torch_savn_matches_jaxnav_on_recorded_episodes():
  spec = tiny_spec()
  cfg = dataclasses.replace(tiny_config(), network=Network(hidden=8, class_dim=4))
  env = make_env(cfg.scenes, spec, 30)
  net = make_net(cfg.network, cfg.priors, spec, env.num_actions, "plain")
  tasks = jax.jit(lambda: episodic_tasks(env, cfg))()
  adaptation = savn.Adaptation(lr=0.5)
  params = {"net": net.init(jax.random.key(1)), "loss": learned_loss(adaptation.every).init(jax.random.key(2))}
  n = 6
  pick = lambda x: x[:n]  # noqa: E731
  steps, _ = savn.play(
    env,
    net,
    adaptation,
    params["net"],
    params["loss"],
    jax.tree_util.tree_map(pick, tasks.pool.params),
    jax.tree_util.tree_map(pick, tasks.pool.obs),
    jax.tree_util.tree_map(pick, tasks.pool.state),
    jax.random.key(3),
    1,
    30,
  )
  # long episodes, so that every inner step takes part; one ends early, so masking does too
  alive = np.ones(steps.alive.shape, bool)
  alive[0, 20:] = False
  done = np.zeros_like(alive)
  done[0, 19] = done[1:, -1] = True
  steps = steps._replace(alive=jax.numpy.asarray(alive), done=jax.numpy.asarray(done))
  value, grads = jax.value_and_grad(lambda p: savn.meta_loss(net, adaptation, p, steps, cfg.learning)[0])(params)

  net_t, loss_t = torch_savn.SavnNet(spec, env.num_actions, 8, 4), torch_savn.LearnedLoss(adaptation.every)
  torch_savn.load_jaxnav(net_t, loss_t, jax.tree_util.tree_map(np.asarray, params))
  tm = lambda x: torch.from_numpy(np.asarray(x).swapaxes(0, 1).copy())  # noqa: E731  (B, H) -> (H, B)
  obs = {k: tm(v) for k, v in steps.obs.items()}
  got = torch_savn.BatchedSavn(net_t, loss_t, adaptation, cfg.learning).replay(
    obs, tm(steps.prev_action).long(), tm(steps.action).long(), tm(steps.reward), tm(steps.alive)
  )
  got.backward()
  np.testing.assert_allclose(got.item(), float(value), rtol=1e-5)
  want = torch_savn.state_dict_of(jax.tree_util.tree_map(np.asarray, grads["net"]))
  g = grads["net"]["core"]
  want.update({"core_wx": np.asarray(g["wx"]).T, "core_wh": np.asarray(g["wh"]).T, "core_b": np.asarray(g["b"])})
  for name, p in net_t.named_parameters():
    np.testing.assert_allclose(p.grad.numpy(), np.asarray(want[name]), rtol=2e-3, atol=2e-6, err_msg=name)
  for name in ("conv1", "conv2"):
    np.testing.assert_allclose(
      getattr(loss_t, name).weight.grad.numpy(),
      np.asarray(grads["loss"][name]["w"]).transpose(1, 2, 0),
      rtol=2e-3,
      atol=2e-6,
    )
    np.testing.assert_allclose(
      getattr(loss_t, name).bias.grad.numpy(), np.asarray(grads["loss"][name]["b"]), rtol=2e-3, atol=2e-6
    )
