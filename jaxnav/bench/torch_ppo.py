"""The objnav bench's PyTorch peer: jaxnav's actor-critic (feed-forward or LSTM core) and PPO (cleanrl's ppo.py and
ppo_atari_lstm.py) on MuJoCo C envs."""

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
  """jaxnav.nn.actor_critic: the same layers, inputs and initialisation; obs leaves (..., per-env shape) as the
  MuJoCo C envs write them. Core "ff": forward(obs, prev_action) -> (logits (..., A), value (...)); core "lstm"
  (an nn.LSTMCell: PyTorch's gate order is jaxnav's): step(...) one step of a batch, unroll(...) a (T, b) stretch.
  The cell's two biases hold jaxnav's one (bias_ih = b, bias_hh = 0 when loaded): the same function and gradients,
  though Adam then moves their sum twice as far as jaxnav's single bias (and global-norm clipping counts its
  gradient twice)."""

  def __init__(self, spec: SceneSpec, num_actions: int, hidden: int = 64, class_dim: int = 16, core: str = "ff"):
    super().__init__()
    if core not in ("ff", "lstm"):
      raise ValueError(f"core {core!r} is unknown (choose from ff, lstm)")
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
    self.core = nn.LSTMCell(hidden, hidden) if core == "lstm" else None
    with torch.no_grad():
      self.policy.weight.mul_(0.01)  # a near-uniform first policy, as jaxnav's init
      if self.core is not None:  # jaxnav's lstm init: Glorot weights, biases 0 but the forget gate's 1
        nn.init.xavier_uniform_(self.core.weight_ih)
        nn.init.xavier_uniform_(self.core.weight_hh)
        nn.init.zeros_(self.core.bias_ih)
        nn.init.zeros_(self.core.bias_hh)
        self.core.bias_ih[hidden : 2 * hidden] = 1.0

  def forward(self, obs: dict, prev_action: torch.Tensor):
    x = self.features(obs, prev_action)
    return self.policy(x), self.value(x).squeeze(-1)

  def step(self, obs: dict, prev_action, state, start):
    """One step of b envs from core state (h, c) (each (b, hidden)), zeroed where `start` (b,): (logits, value,
    state). The ff core has no state (pass None)."""
    x = self.features(obs, prev_action)
    if self.core is not None:
      state = self.core(x, reset(state, start))
      x = state[0]
    return self.policy(x), self.value(x).squeeze(-1), state

  def unroll(self, obs: dict, prev_action, state, start):
    """T steps of b envs (leaves (T, b, ...)) from core state `state`, zeroed where `start` (T, b): (logits (T, b,
    A), values (T, b)). The encoder and heads run batched over all T·b steps, the cell step by step (as cleanrl's
    ppo_atari_lstm.py replays a minibatch's sequences)."""
    x = self.features(obs, prev_action)
    if self.core is not None:
      outputs = []
      for t in range(x.shape[0]):
        state = self.core(x[t], reset(state, start[t]))
        outputs.append(state[0])
      x = torch.stack(outputs)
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


def reset(state, start):
  """The core state (h, c) zeroed in the rows where an episode starts (start: (b,) bool)."""
  keep = (~start).float()[:, None]
  return state[0] * keep, state[1] * keep


def lstm_state_of(core: dict) -> dict:
  """jaxnav's lstm parameters {wx, wh, b} as ActorCritic's core (nn.LSTMCell) state_dict entries."""
  t = lambda x: torch.from_numpy(np.array(x).T.copy())  # noqa: E731 - (in, 4h) -> (4h, in)
  b = torch.from_numpy(np.array(core["b"]))
  return {"core.weight_ih": t(core["wx"]), "core.weight_hh": t(core["wh"]), "core.bias_ih": b, "core.bias_hh": 0 * b}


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
  """One agent trained as cleanrl's ppo.py (core "ff") or ppo_atari_lstm.py (core "lstm") trains: rollouts of
  `rollout` steps of its MuJoCo C envs (scenes: (xml, geom_cls, spawn, room_type, target) each, stepped in place as
  mujoco_c.lean_rollout) with one batched no-grad forward a step, then GAE and `learning.epochs` ×
  `learning.minibatches` clipped PPO steps (the envs split into minibatches of whole sequences, each replayed from
  the core state its rollout began with, as jaxnav's trainer) with Adam and global-norm clipping. `env_s` and
  `total_s` add up where the time of `update()` goes."""

  def __init__(
    self,
    spec: SceneSpec,
    scenes: list,
    learning: Learning,
    rollout: int,
    hidden: int,
    class_dim: int,
    seed: int = 0,
    core: str = "ff",
  ):
    torch.manual_seed(seed)
    self.learning, self.rollout, n = learning, rollout, len(scenes)
    self.obs = batch_observation(spec, n)  # the envs write their observations into these rows
    self.envs = lean_envs(spec, scenes, self.obs)
    for env in self.envs:
      env.restart()
    self.obs["target"] = np.array([s[4] for s in scenes], np.int64)
    self.num_actions = self.envs[0].action_space.n
    self.net = ActorCritic(spec, self.num_actions, hidden, class_dim, core)
    self.opt = adam(self.net.parameters(), learning.lr)
    self.step_obs = {k: torch.from_numpy(v) for k, v in self.obs.items()}  # the same memory, seen by torch
    self.buffer = {k: torch.zeros((rollout,) + v.shape, dtype=v.dtype) for k, v in self.step_obs.items()}
    self.prev = torch.full((n,), self.num_actions)  # 'none': every env starts an episode
    self.start = torch.ones(n, dtype=torch.bool)
    self.state = (torch.zeros(n, hidden), torch.zeros(n, hidden)) if core == "lstm" else None
    self.rewards, self.dones = np.zeros((rollout, n), np.float32), np.zeros((rollout, n), bool)
    self.truncated = np.zeros((rollout, n), bool)
    self.env_s = self.total_s = 0.0

  def update(self) -> None:
    """One rollout and one PPO update."""
    start = time.perf_counter()
    L, T, n = self.learning, self.rollout, len(self.envs)
    prevs, actions = torch.zeros((T, n), dtype=torch.long), torch.zeros((T, n), dtype=torch.long)
    starts = torch.zeros((T, n), dtype=torch.bool)
    log_probs, values, finals = torch.zeros((T, n)), torch.zeros((T, n)), torch.zeros((T, n))
    first_state = self.state  # the core state the rollout begins with: each minibatch's replay starts there
    for t in range(T):
      for k, v in self.step_obs.items():
        self.buffer[k][t].copy_(v)
      prevs[t], starts[t] = self.prev, self.start
      with torch.no_grad():
        logits, values[t], self.state = self.net.step(self.step_obs, self.prev, self.state, self.start)
        actions[t] = torch.distributions.Categorical(logits=logits).sample()
        log_probs[t] = F.log_softmax(logits, -1).gather(-1, actions[t, :, None]).squeeze(-1)
      t_env = time.perf_counter()
      for i, (env, a) in enumerate(zip(self.envs, actions[t].tolist())):
        self.rewards[t, i], terminated, truncated, _ = env.transition(a)
        self.dones[t, i], self.truncated[t, i] = terminated or truncated, truncated
        if truncated:  # the cut-off episode's last observation, valued before the restart overwrites its row
          env.observe()
          finals[t, i] = self.final_value(i, actions[t, i : i + 1])
        if self.dones[t, i]:
          env.restart()
        else:
          env.observe()
      self.env_s += time.perf_counter() - t_env
      done = torch.from_numpy(self.dones[t])
      self.prev, self.start = torch.where(done, self.num_actions, actions[t]), done.clone()  # dones[t] is reused
    with torch.no_grad():
      _, last_value, _ = self.net.step(self.step_obs, self.prev, self.state, self.start)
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

    for _ in range(L.epochs):
      for idx in torch.randperm(n).view(L.minibatches, -1):  # whole sequences of a minibatch's envs: (T, b, ...)
        state = None if first_state is None else (first_state[0][idx], first_state[1][idx])
        logits, value = self.net.unroll(
          {k: v[:, idx] for k, v in self.buffer.items()}, prevs[:, idx], state, starts[:, idx]
        )
        loss = ppo_loss(
          logits,
          value,
          actions[:, idx],
          log_probs[:, idx],
          values[:, idx],
          advantages[:, idx],
          returns[:, idx],
          L.clip,
          L.value_coef,
          L.entropy,
        )
        self.opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.net.parameters(), L.max_grad_norm)
        self.opt.step()
    self.total_s += time.perf_counter() - start

  @torch.no_grad()
  def final_value(self, i: int, action):
    """The value of env i's observation now (its cut-off episode's last), from its core state after the step."""
    state = None if self.state is None else (self.state[0][i : i + 1], self.state[1][i : i + 1])
    obs = {k: v[i : i + 1] for k, v in self.step_obs.items()}
    return self.net.step(obs, action, state, torch.zeros(1, dtype=torch.bool))[1][0]
