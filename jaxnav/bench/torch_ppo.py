"""The objnav bench's PyTorch peer: jaxnav's feed-forward actor-critic and PPO (cleanrl's ppo.py) on MuJoCo C envs."""

import time

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from jaxnav.algos.on_policy import Learning
from jaxnav.mujoco_c import batch_observation, lean_envs
from jaxnav.nn.actor_critic import RAY_FEATURES, class_tables
from jaxnav.spec import SceneSpec

LAYERS = (
  "project",
  "target_project",
  "ray_unit",
  "rays",
  "mix",
  "policy",
  "value",
)  # jaxnav's parameter names, in order


class ActorCritic(nn.Module):
  """jaxnav.nn.actor_critic with core "ff": the same layers, inputs and initialisation; forward(obs, prev_action)
  -> (logits (..., A), value (...)) with obs leaves (..., per-env shape) as the MuJoCo C envs write them."""

  def __init__(self, spec: SceneSpec, num_actions: int, hidden: int = 64, class_dim: int = 16):
    super().__init__()
    classes, target_words, cosine = (torch.from_numpy(x) for x in class_tables(spec))
    # constants, not parameters: kept out of the state_dict that jaxnav's parameters load into
    self.register_buffer("classes", classes, persistent=False)
    self.register_buffer("target_words", target_words, persistent=False)
    self.register_buffer("target_cosine", cosine.T.contiguous(), persistent=False)  # (T, C): a row per target
    self.num_actions, self.max_range = num_actions, spec.sensor["max_range"]
    num_classes = classes.shape[0]
    self.project = nn.Linear(classes.shape[1], class_dim, bias=False)
    self.target_project = nn.Linear(target_words.shape[1], class_dim, bias=False)
    self.ray_unit = nn.Linear(class_dim + 2, RAY_FEATURES)
    self.rays = nn.Linear(spec.sensor["rays"] * RAY_FEATURES, hidden)
    self.mix = nn.Linear(hidden + 3 * num_classes + 3 + spec.num_rooms + class_dim + num_actions + 1, hidden)
    self.policy = nn.Linear(hidden, num_actions)
    self.value = nn.Linear(hidden, 1)
    for name in LAYERS:  # as jaxnav's dense layers: Glorot uniform weights, zero biases
      layer = getattr(self, name)
      nn.init.xavier_uniform_(layer.weight)
      if layer.bias is not None:
        nn.init.zeros_(layer.bias)
    with torch.no_grad():
      self.policy.weight.mul_(0.01)  # a near-uniform first policy, as jaxnav's init

  def forward(self, obs: dict, prev_action: torch.Tensor):
    x = self.features(obs, prev_action)
    return self.policy(x), self.value(x).squeeze(-1)

  def features(self, obs: dict, prev_action: torch.Tensor):
    """The encoder's output (..., hidden): the core's input."""
    target = obs["target"]
    sim = self.target_cosine[target]  # (..., C)
    cls = obs["classes"].long()  # (..., R)
    ray = torch.cat(
      [self.project(self.classes)[cls], (obs["depth"] / self.max_range)[..., None], sim.gather(-1, cls)[..., None]], -1
    )  # (..., R, e + 2)
    ray = F.relu(self.rays(F.relu(self.ray_unit(ray)).flatten(-2)))
    views = obs["views"].float()  # (..., 3, C)
    view_sim = (views * sim[..., None, :] - (1 - views)).amax(-1)  # (..., 3): −1 where a view sees nothing
    x = torch.cat(
      [
        ray,
        views.flatten(-2),
        view_sim,
        obs["room"].float(),
        self.target_project(self.target_words)[target],
        F.one_hot(prev_action, self.num_actions + 1).float(),
      ],
      -1,
    )
    return F.relu(self.mix(x))


def state_dict_of(params: dict) -> dict:
  """jaxnav's actor-critic parameters as ActorCritic's state_dict: each dense layer's (in, out) w transposed to
  nn.Linear's (out, in) weight."""
  out = {}
  for name in LAYERS:
    out[f"{name}.weight"] = torch.from_numpy(np.array(params[name]["w"]).T.copy())
    if "b" in params[name]:
      out[f"{name}.bias"] = torch.from_numpy(np.array(params[name]["b"]))
  return out


def gae(rewards, values, dones, last_value, gamma: float, lam: float, truncated=None, final_values=None):
  """jaxnav.algos.a2c_ppo.gae: (advantages, returns), each (T, B); dones[t] ends the episode at step t, and where
  truncated[t] (a time-limit cut-off) its return continues with final_values[t]."""
  keep = 1.0 - dones.float()
  boot = keep if truncated is None else torch.maximum(keep, truncated.float())
  advantages = torch.zeros_like(values)
  carry, next_value = torch.zeros_like(last_value), last_value
  for t in reversed(range(values.shape[0])):
    if truncated is not None:
      next_value = torch.where(truncated[t], final_values[t], next_value)
    delta = rewards[t] + gamma * next_value * boot[t] - values[t]
    carry = delta + gamma * lam * keep[t] * carry
    advantages[t], next_value = carry, values[t]
  return advantages, advantages + values


def ppo_loss(
  logits,
  values,
  actions,
  old_log_probs,
  old_values,
  advantages,
  returns,
  clip: float,
  value_coef: float,
  entropy_coef: float,
):
  """jaxnav.algos.a2c_ppo.ppo_loss: clipped surrogate, clipped value loss, entropy bonus; Â normalised over the
  minibatch (population std, as jnp.std)."""
  advantages = (advantages - advantages.mean()) / (advantages.std(correction=0) + 1e-8)
  log_p = F.log_softmax(logits, -1)
  ratio = torch.exp(log_p.gather(-1, actions[..., None]).squeeze(-1) - old_log_probs)
  policy = -torch.minimum(ratio * advantages, ratio.clamp(1 - clip, 1 + clip) * advantages).mean()
  clipped = old_values + (values - old_values).clamp(-clip, clip)
  value = 0.5 * torch.maximum((values - returns) ** 2, (clipped - returns) ** 2).mean()
  entropy = -(log_p.exp() * log_p).sum(-1).mean()
  return policy + value_coef * value - entropy_coef * entropy


def adam(params, lr: float):
  """torch.optim.Adam, fused where this torch has a fused CPU kernel, else the multi-tensor one."""
  params = list(params)
  try:
    return torch.optim.Adam(params, lr=lr, fused=True)
  except RuntimeError:
    return torch.optim.Adam(params, lr=lr, foreach=True)


class PPO:
  """One agent trained as cleanrl's ppo.py trains: rollouts of `rollout` steps of its MuJoCo C envs (scenes: (xml,
  geom_cls, spawn, room_type, target) each, stepped in place as mujoco_c.lean_rollout) with one batched no-grad
  forward a step, then GAE and `learning.epochs` × `learning.minibatches` clipped PPO steps (the envs split into
  minibatches, as jaxnav's trainer) with Adam and global-norm clipping. `env_s` and `total_s` add up where the
  time of `update()` goes."""

  def __init__(
    self, spec: SceneSpec, scenes: list, learning: Learning, rollout: int, hidden: int, class_dim: int, seed: int = 0
  ):
    torch.manual_seed(seed)
    self.learning, self.rollout, n = learning, rollout, len(scenes)
    self.obs = batch_observation(spec, n)  # the envs write their observations into these rows
    self.envs = lean_envs(spec, scenes, self.obs)
    for env in self.envs:
      env.restart()
    self.obs["target"] = np.array([s[4] for s in scenes], np.int64)
    self.num_actions = self.envs[0].action_space.n
    self.net = ActorCritic(spec, self.num_actions, hidden, class_dim)
    self.opt = adam(self.net.parameters(), learning.lr)
    self.step_obs = {k: torch.from_numpy(v) for k, v in self.obs.items()}  # the same memory, seen by torch
    self.buffer = {k: torch.zeros((rollout,) + v.shape, dtype=v.dtype) for k, v in self.step_obs.items()}
    self.prev = torch.full((n,), self.num_actions)  # 'none': every env starts an episode
    self.rewards, self.dones = np.zeros((rollout, n), np.float32), np.zeros((rollout, n), bool)
    self.truncated = np.zeros((rollout, n), bool)
    self.env_s = self.total_s = 0.0

  def update(self) -> None:
    """One rollout and one PPO update."""
    start = time.perf_counter()
    L, T, n = self.learning, self.rollout, len(self.envs)
    prevs, actions = torch.zeros((T, n), dtype=torch.long), torch.zeros((T, n), dtype=torch.long)
    log_probs, values, finals = torch.zeros((T, n)), torch.zeros((T, n)), torch.zeros((T, n))
    for t in range(T):
      for k, v in self.step_obs.items():
        self.buffer[k][t].copy_(v)
      prevs[t] = self.prev
      with torch.no_grad():
        logits, values[t] = self.net(self.step_obs, self.prev)
        actions[t] = torch.distributions.Categorical(logits=logits).sample()
        log_probs[t] = F.log_softmax(logits, -1).gather(-1, actions[t, :, None]).squeeze(-1)
      t_env = time.perf_counter()
      for i, (env, a) in enumerate(zip(self.envs, actions[t].tolist())):
        self.rewards[t, i], terminated, truncated, _ = env.transition(a)
        self.dones[t, i], self.truncated[t, i] = terminated or truncated, truncated
        if truncated:  # the cut-off episode's last observation, valued before the restart overwrites its row
          env.observe()
          with torch.no_grad():
            finals[t, i] = self.net({k: v[i : i + 1] for k, v in self.step_obs.items()}, actions[t, i : i + 1])[1][0]
        if self.dones[t, i]:
          env.restart()
        else:
          env.observe()
      self.env_s += time.perf_counter() - t_env
      done = torch.from_numpy(self.dones[t])
      self.prev = torch.where(done, self.num_actions, actions[t])
    with torch.no_grad():
      _, last_value = self.net(self.step_obs, self.prev)
      advantages, returns = gae(
        torch.from_numpy(self.rewards),
        values,
        torch.from_numpy(self.dones),
        last_value,
        L.gamma,
        L.gae_lambda,
        torch.from_numpy(self.truncated),
        finals,
      )

    def rows(x, idx):  # a minibatch's envs, all their steps: (T, b, ...) -> (T·b, ...)
      return x[:, idx].flatten(0, 1)

    for _ in range(L.epochs):
      for idx in torch.randperm(n).view(L.minibatches, -1):
        logits, value = self.net({k: rows(v, idx) for k, v in self.buffer.items()}, rows(prevs, idx))
        loss = ppo_loss(
          logits,
          value,
          rows(actions, idx),
          rows(log_probs, idx),
          rows(values, idx),
          rows(advantages, idx),
          rows(returns, idx),
          L.clip,
          L.value_coef,
          L.entropy,
        )
        self.opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.net.parameters(), L.max_grad_norm)
        self.opt.step()
    self.total_s += time.perf_counter() - start
