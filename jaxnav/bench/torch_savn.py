"""The SAVN bench's PyTorch peers: jaxnav's LSTM actor-critic and SAVN's learned loss, meta-trained as allenai/savn
does it (one episode at a time through gymnasium, `create_graph=True` inner steps, the episode's A2C loss backed up
to θ₀ and φ), and the same code vectorised with torch.func over a batch of episodes (one batched forward a step)."""

import time

import numpy as np
import torch
from torch import nn
from torch.func import functional_call, vmap
from torch.nn import functional as F

from jaxnav.bench.torch_ppo import ActorCritic, adam, gae, state_dict_of
from jaxnav.mujoco_c import batch_observation, lean_envs


class SavnNet(ActorCritic):
  """jaxnav.nn.actor_critic with core "lstm": forward(obs, prev_action, (h, c)) -> (logits, value, (h, c))."""

  def __init__(self, spec, num_actions: int, hidden: int = 64, class_dim: int = 16):
    super().__init__(spec, num_actions, hidden, class_dim)
    # jaxnav's cell: one bias (nn.LSTMCell's two would each take the inner step, moving the bias twice as far)
    self.hidden_size = hidden
    self.core_wx, self.core_wh = (
      nn.Parameter(torch.empty(4 * hidden, hidden)),
      nn.Parameter(torch.empty(4 * hidden, hidden)),
    )
    nn.init.xavier_uniform_(self.core_wx)
    nn.init.xavier_uniform_(self.core_wh)
    self.core_b = nn.Parameter(torch.zeros(4 * hidden))
    with torch.no_grad():
      self.core_b[hidden : 2 * hidden] = 1.0  # PyTorch's gate order i, f, g, o is jaxnav's; forget bias 1

  def forward(self, obs: dict, prev_action: torch.Tensor, hc):
    # the cell written out (as savn's functional forward does): torch.func.vmap has no batching rule for lstm_cell
    x, (h, c) = self.features(obs, prev_action), hc
    i, f, g, o = (F.linear(x, self.core_wx, self.core_b) + F.linear(h, self.core_wh)).chunk(4, -1)
    c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
    h = torch.sigmoid(o) * torch.tanh(c)
    return self.policy(h), self.value(h).squeeze(-1), (h, c)


class LearnedLoss(nn.Module):
  """savn's learned loss: Conv1d(k, 10, 2), leaky ReLU, Conv1d(10, 1, 2, dilation 2), the output's L2 norm."""

  def __init__(self, steps: int):
    super().__init__()
    self.conv1, self.conv2 = nn.Conv1d(steps, 10, 2), nn.Conv1d(10, 1, 2, dilation=2)

  def forward(self, x):  # x: (k, F) -> ()
    return self.conv2(F.leaky_relu(self.conv1(x[None])))[0].norm()


def load_jaxnav(net: SavnNet, loss: LearnedLoss, params: dict) -> None:
  """jaxnav's {"net", "loss"} parameters into the torch modules (dense w transposed, conv taps to torch's layout)."""
  p = params["net"]
  sd = state_dict_of(p)
  sd["core_wx"] = torch.from_numpy(np.array(p["core"]["wx"]).T.copy())
  sd["core_wh"] = torch.from_numpy(np.array(p["core"]["wh"]).T.copy())
  sd["core_b"] = torch.from_numpy(np.array(p["core"]["b"]))
  net.load_state_dict(sd)
  conv = {}
  for name in ("conv1", "conv2"):
    conv[f"{name}.weight"] = torch.from_numpy(np.array(params["loss"][name]["w"]).transpose(1, 2, 0).copy())
    conv[f"{name}.bias"] = torch.from_numpy(np.array(params["loss"][name]["b"]))
  loss.load_state_dict(conv)


def a2c(logits, values, actions, rewards, alive, learning):
  """jaxnav's savn.meta_loss on (H, B) steps: GAE without bootstrap past each episode's end, masked means."""
  mask = alive.float()
  ends = alive & ~torch.cat([alive[1:], torch.zeros_like(alive[:1])])
  adv, ret = gae(
    rewards * mask, values.detach(), ends, torch.zeros(values.shape[1]), learning.gamma, learning.gae_lambda
  )
  n = mask.sum().clamp(min=1.0)
  log_p = F.log_softmax(logits, -1)
  policy = -(log_p.gather(-1, actions[..., None]).squeeze(-1) * adv * mask).sum() / n
  value = 0.5 * ((ret - values) ** 2 * mask).sum() / n
  entropy = (-(log_p.exp() * log_p).sum(-1) * mask).sum() / n
  return policy + learning.value_coef * value - learning.entropy * entropy


class BatchedSavn:
  """SAVN over a batch of B episodes with torch.func: θ stacked B times (one copy per episode), one vmapped
  functional forward a step, the inner step the gradient of the episodes' summed learned losses with respect to
  the stacked θ (each episode's own: they do not mix), `create_graph=True`."""

  def __init__(self, net: SavnNet, loss: LearnedLoss, adaptation, learning):
    self.net, self.loss, self.adaptation, self.learning = net, loss, adaptation, learning
    self.step_fn = vmap(lambda p, o, a, h, c: functional_call(net, p, (o, a, (h, c))))
    self.loss_fn = vmap(lambda p, x: functional_call(loss, p, (x,)), in_dims=(None, 0))

  def start(self, batch: int) -> dict:
    return {n: p.unsqueeze(0).expand((batch,) + p.shape) for n, p in self.net.named_parameters()}

  def step(self, theta, obs, prev, hc):
    logits, value, (h, c) = self.step_fn(
      theta, {k: v[:, None] for k, v in obs.items()}, prev[:, None], hc[0][:, None], hc[1][:, None]
    )
    return logits[:, 0], value[:, 0], (h[:, 0], c[:, 0])

  def adapt(self, theta, rows, alive):
    """rows: the segment's (k, B, hidden + A); alive (B,) bool: the episodes that go on adapt."""
    value = self.loss_fn(dict(self.loss.named_parameters()), rows.transpose(0, 1)).sum()
    grads = torch.autograd.grad(value, list(theta.values()), create_graph=True, allow_unused=True)
    lr = self.adaptation.lr * alive.float()
    return {
      n: p if g is None else p - lr.view((-1,) + (1,) * (p.dim() - 1)) * g for (n, p), g in zip(theta.items(), grads)
    }  # the value head is no input of the learned loss

  def replay(self, obs, prev, actions, rewards, alive):
    """The meta-loss of recorded (H, B) episodes (jaxnav's savn.meta_loss): the test's check of the peer."""
    H, B = actions.shape
    theta, hc = self.start(B), (torch.zeros(B, self.net.hidden_size),) * 2
    logits, values, rows = [], [], []
    for t in range(H):
      lg, v, hc = self.step(theta, {k: x[t] for k, x in obs.items()}, prev[t], hc)
      logits.append(lg)
      values.append(v)
      rows.append(torch.cat([hc[0], F.softmax(lg, -1)], -1))
      if (t + 1) % self.adaptation.every == 0 and (t + 1) // self.adaptation.every <= self.adaptation.times:
        going = alive[t] & (alive[t + 1] if t + 1 < H else torch.zeros_like(alive[t]))
        theta = self.adapt(theta, torch.stack(rows[-self.adaptation.every :]), going)
    return a2c(torch.stack(logits), torch.stack(values), actions, rewards, alive, self.learning)


def _to_torch(obs: dict) -> dict:
  return {k: torch.from_numpy(np.asarray(v)) for k, v in obs.items()}


class LoopTrainer:
  """allenai/savn's worker: one episode at a time in a gymnasium env (`MujocoObjectNav.reset/step`), the adapted
  parameters a dict of tensors, a `create_graph=True` inner step every k steps while fewer than `times`, then the
  episode's A2C loss backed up to θ₀ and φ and one Adam step. `episode(env)` trains on one episode."""

  def __init__(self, spec, adaptation, learning, horizon: int, hidden: int, class_dim: int, seed: int = 0):
    torch.manual_seed(seed)
    self.net = SavnNet(spec, 4, hidden, class_dim)
    self.loss = LearnedLoss(adaptation.every)
    self.adaptation, self.learning, self.horizon = adaptation, learning, horizon
    self.opt = adam(list(self.net.parameters()) + list(self.loss.parameters()), learning.lr)
    self.steps = self.episodes = 0  # played so far (the bench reports their mean length)

  def episode(self, env) -> None:
    k, A = self.adaptation.every, self.net.num_actions
    theta = dict(self.net.named_parameters())
    obs, _ = env.reset()
    hc = (torch.zeros(1, self.net.hidden_size),) * 2
    prev = torch.tensor([A])
    logits, values, actions, rewards, rows, adapted = [], [], [], [], [], 0
    for t in range(self.horizon):
      o = {key: v[None] for key, v in _to_torch({**obs, "target": np.int64(obs["target"])}).items()}
      lg, v, hc = functional_call(self.net, theta, (o, prev, hc))
      prob = F.softmax(lg, -1)
      action = int(torch.multinomial(prob.detach(), 1))
      obs, reward, terminated, truncated, _ = env.step(action)
      logits.append(lg[0])
      values.append(v[0])
      actions.append(action)
      rewards.append(reward)
      rows.append(torch.cat([hc[0][0], prob[0]]))
      prev = torch.tensor([action])
      if terminated or truncated:
        break
      if (t + 1) % k == 0 and adapted < self.adaptation.times:
        inner = self.loss(torch.stack(rows[-k:]))
        grads = torch.autograd.grad(inner, list(theta.values()), create_graph=True, allow_unused=True)
        theta = {n: p if g is None else p - self.adaptation.lr * g for (n, p), g in zip(theta.items(), grads)}
        adapted += 1
    n = len(actions)
    self.steps, self.episodes = self.steps + n, self.episodes + 1
    loss = a2c(
      torch.stack(logits)[:, None],
      torch.stack(values)[:, None],
      torch.tensor(actions)[:, None],
      torch.tensor(rewards, dtype=torch.float32)[:, None],
      torch.ones(n, 1, dtype=torch.bool),
      self.learning,
    )
    self.opt.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(list(self.net.parameters()) + list(self.loss.parameters()), self.learning.max_grad_norm)
    self.opt.step()


class VmapTrainer:
  """The same meta-training over B MuJoCo C episodes at once (BatchedSavn), the envs stepped in place as the
  other peers step them; `update()` trains on one batch of B episodes."""

  def __init__(
    self, spec, scenes: list, adaptation, learning, horizon: int, hidden: int, class_dim: int, seed: int = 0
  ):
    torch.manual_seed(seed)
    self.net, self.loss = SavnNet(spec, 4, hidden, class_dim), LearnedLoss(adaptation.every)
    self.batched = BatchedSavn(self.net, self.loss, adaptation, learning)
    self.obs = batch_observation(spec, len(scenes))
    self.envs = lean_envs(spec, scenes, self.obs)
    self.obs["target"] = np.array([s[4] for s in scenes], np.int64)
    self.step_obs = _to_torch(self.obs)  # the same memory, seen by torch
    self.adaptation, self.learning, self.horizon = adaptation, learning, horizon
    self.params = list(self.net.parameters()) + list(self.loss.parameters())
    self.opt = adam(self.params, learning.lr)
    self.env_s = 0.0
    self.steps = self.episodes = 0  # played so far (the bench reports their mean length)

  def update(self) -> None:
    B, k, A = len(self.envs), self.adaptation.every, self.net.num_actions
    for env in self.envs:
      env.restart()
    theta, hc = self.batched.start(B), (torch.zeros(B, self.net.hidden_size),) * 2
    prev, alive = torch.full((B,), A), torch.ones(B, dtype=torch.bool)
    logits, values, actions, rewards, lives, rows = [], [], [], [], [], []
    for t in range(self.horizon):
      lg, v, hc = self.batched.step(theta, self.step_obs, prev, hc)
      prob = F.softmax(lg, -1)
      action = torch.multinomial(prob.detach(), 1)[:, 0]
      reward = torch.zeros(B)
      t0 = time.perf_counter()
      still = alive.clone()
      for i in torch.nonzero(alive)[:, 0].tolist():
        r, terminated, truncated, _ = self.envs[i].transition(int(action[i]))
        reward[i] = r
        if terminated or truncated:
          still[i] = False
        else:
          self.envs[i].observe()
      self.env_s += time.perf_counter() - t0
      logits.append(lg)
      values.append(v)
      actions.append(action)
      rewards.append(reward)
      lives.append(alive)
      rows.append(torch.cat([hc[0], prob], -1))
      alive, prev = still, action
      if (t + 1) % k == 0 and (t + 1) // k <= self.adaptation.times:
        theta = self.batched.adapt(theta, torch.stack(rows[-k:]), alive)
      if not alive.any():
        break
    self.steps, self.episodes = self.steps + int(torch.stack(lives).sum()), self.episodes + B
    loss = a2c(
      torch.stack(logits),
      torch.stack(values),
      torch.stack(actions),
      torch.stack(rewards),
      torch.stack(lives),
      self.learning,
    )
    self.opt.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(self.params, self.learning.max_grad_norm)
    self.opt.step()
