"""`python -m jaxnav.bench keys`: keys-study training, jaxnav's vmapped agents vs PyTorch (a loop, torch.func).

Every implementation trains `agents` independent keys-study agents (GCN policy, 10 picks without repeats, REINFORCE
with γ = 0, a moving-average baseline per pick and an entropy bonus, one Adam update per episode) on the same
pre-sampled maps: each agent draws its episodes from the maps of its placement model. With --devices N jaxnav
shards the agents over N host devices and each PyTorch peer splits them over N single-threaded processes, one per
core. torch is optional.
"""

import math
import os
import statistics
import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim, semantics
from jaxnav.bench.timing import interleaved_rates, median_ratio
from jaxnav.bench.workers import Workers, pin
from jaxnav.spec import SceneSpec, load_spec
from jaxnav.splits import held_out
from jaxnav.tasks.keys import env, policy
from jaxnav.tasks.keys.config import KeysConfig
from jaxnav.tasks.keys.trainer import agent_rules, make_agent_update


def make_pools(cfg: KeysConfig, spec: SceneSpec, maps: int, key) -> env.KeysTask:
  """(M, maps) tasks: `maps` episodes (house, objects, target) of each placement model."""
  rules = agent_rules(spec, cfg)[:: cfg.inits]  # one row per model
  targets = jnp.asarray(~held_out(spec, cfg.splits.held_out_targets, 1))
  sample = jax.vmap(jax.vmap(lambda k, r: env.sample_task(k, spec, r, targets), (0, None)))
  return jax.jit(sample)(jax.random.split(key, (cfg.models, maps)), rules)


def network_flops(spec: SceneSpec, n_pose: int, n_landmark: int) -> float:
  """Matmul flops (2·m·n·k each) of one episode as tasks.keys.policy computes it — vocabulary and target projections,
  Â[pose, landmark] (YΘ), the head on pose nodes with f1's target half once — forward plus a backward counted
  as twice the forward."""
  d, h = semantics.class_vectors(spec)[0].shape[1], policy.HIDDEN
  forward = 2 * (
    spec.num_furniture * d * h + d * h + n_pose * n_landmark * h + h * 64 + n_pose * (h * 64 + 64 * 32 + 32)
  )
  return 3.0 * forward


def make_jax_train(cfg: KeysConfig, spec: SceneSpec, pools: env.KeysTask, episodes: int):
  """train(params, key) -> params: `episodes` single-episode updates per agent, all agents in one program — the
  study's own update step, its episodes drawn from the agent's model's pre-sampled maps."""
  maps = pools.target.shape[1]
  opt_init = optim.adam(cfg.lr).init

  def pool_task(key, model):
    return jax.tree_util.tree_map(lambda x: x[model, jax.random.randint(key, (), 0, maps)], pools)

  update = make_agent_update(cfg, spec, pool_task)

  def agent(params, key, model):
    carry = (params, opt_init(params), jnp.zeros(env.MAX_PICKS))
    return jax.lax.scan(lambda c, k: (update(c, k, model)[0], None), carry, jax.random.split(key, episodes))[0][0]

  models = jnp.arange(cfg.agents) // cfg.inits
  return jax.jit(lambda params, key: jax.vmap(agent)(params, jax.random.split(key, cfg.agents), models))


# ----------------------------------------------------------------------------------------- PyTorch peers
# torch.optim.Adam's implementation for each peer (on CPU its default is the per-tensor for-loop): the fastest on
# this 2-core machine, the bench's workloads at its default sizes, variants alternated over 5 rounds, medians in
# episodes/s as for-loop / foreach / fused — 2 threads, 200 agents: loop 546 / 543 / 624, torch.func 4,044 / 4,125 /
# 5,460; 1 thread, 100 agents (a --devices 2 worker's share): loop 544 / 571 / 649, torch.func 2,326 / 2,275 / 3,180
TORCH_ADAM = {"loop": "fused", "vmap": "fused"}
ADAM_FLAGS = {"for-loop": {"foreach": False}, "foreach": {"foreach": True}, "fused": {"fused": True}}


class TorchModel(NamedTuple):
  """The PyTorch peers' pieces, one definition for both peers and for tests/test_keys_peer.py."""

  policy: type  # GCNPolicy(): the network, an nn.Module
  episode_loss: Callable  # (logits, pose_mask, goal, uniform, baseline) -> (surrogate, reward, taken)
  update: Callable  # (net, opt, task, uniform, baseline) -> baseline: one agent's Adam step
  stacked_update: Callable  # (params, opt, task, uniform, baseline) -> baseline: every stacked agent's step


def torch_adam(params, lr: float, variant: str):
  """torch.optim.Adam in its `variant` implementation (a key of ADAM_FLAGS)."""
  import torch

  return torch.optim.Adam(params, lr=lr, **ADAM_FLAGS[variant])


def torch_model(cfg: KeysConfig, spec: SceneSpec, n_pose: int) -> TorchModel:
  """The keys study's network, episode surrogate and Adam steps in PyTorch, written as a PyTorch user would
  (nn.Module + torch.optim; torch.func for the stacked agents)."""
  import torch
  from torch import nn
  from torch.func import functional_call, grad, vmap

  furniture_vec, target_vec = (torch.from_numpy(np.asarray(v)) for v in semantics.class_vectors(spec))
  k_picks = env.MAX_PICKS

  class GCNPolicy(nn.Module):
    def __init__(self):
      super().__init__()
      d, h = furniture_vec.shape[1], policy.HIDDEN
      self.theta = nn.Parameter(torch.empty(d, h))
      self.head = nn.Sequential(nn.Linear(2 * h, 64), nn.ReLU(), nn.Linear(64, 32), nn.ReLU(), nn.Linear(32, 1))
      for w in [self.theta] + [layer.weight for layer in self.head[::2]]:  # as policy.init: Glorot, zero biases
        nn.init.xavier_uniform_(w)
      for layer in self.head[::2]:
        nn.init.zeros_(layer.bias)

    def forward(self, node_class, adj, target):
      """As policy.logits: pose rows of ReLU(Â Y Θ) only, f1's target half once per map."""
      p = n_pose
      a = adj + torch.eye(adj.shape[-1])
      d = a.sum(-1).rsqrt()
      a_pose_landmark = d[:p, None] * a[:p, p:] * d[None, p:]
      projected = furniture_vec @ self.theta  # (F, 64): the vocabulary once, nodes gather
      landmark = node_class[p:]
      y = torch.where(landmark[:, None] >= 0, projected[landmark.clamp(min=0)], 0.0)
      z = torch.relu(a_pose_landmark @ y)
      z_target = torch.relu(target_vec.index_select(0, target.reshape(1))[0] @ self.theta)
      first = self.head[0]
      h = torch.relu(
        z @ first.weight[:, : policy.HIDDEN].T + (z_target @ first.weight[:, policy.HIDDEN :].T + first.bias)
      )
      out = self.head[2:](h).squeeze(-1)
      return torch.cat([out, torch.full((node_class.shape[0] - p,), policy.LANDMARK_LOGIT)])

  def episode_loss(logits, pose_mask, goal, uniform, baseline):
    """REINFORCE surrogate of one episode of 10 picks without repeats (Gumbel top-k), as env.rollout."""
    masked = logits.masked_fill(~pose_mask, -math.inf)
    picks = torch.topk(masked - torch.log(-torch.log(uniform)), k_picks).indices
    one_hot = (picks[:, None] == torch.arange(logits.shape[0])).float()  # F.one_hot does not vmap
    removed = one_hot.cumsum(0) - one_hot
    remaining = masked[None, :].masked_fill(removed > 0, -math.inf)
    log_probs = masked[picks] - torch.logsumexp(remaining, -1)
    hit = goal[picks]
    first = torch.argmax(hit.int())
    success = hit.any()
    steps = torch.where(success, first + 1, k_picks)
    taken = torch.arange(k_picks) < steps
    reward = (success & (torch.arange(k_picks) == steps - 1)).float()
    log_p = torch.log_softmax(logits.masked_fill(~pose_mask, -1e9), -1)
    entropy = -(torch.where(pose_mask, log_p.exp() * log_p, 0.0)).sum()
    surrogate = -(torch.where(taken, log_probs * (reward - baseline), 0.0)).sum()
    return surrogate - cfg.entropy * entropy, reward.detach(), taken

  def ema(baseline, reward, taken):
    decay = torch.where(taken, cfg.baseline_decay, 1.0)
    return decay * baseline + (1 - decay) * reward

  def update(net, opt, task, uniform, baseline):
    """One episode and one Adam step of one agent; returns its next baseline."""
    logits = net(task["node_class"], task["adj"], task["target"])
    loss, reward, taken = episode_loss(logits, task["pose_mask"], task["goal"], uniform, baseline)
    opt.zero_grad()
    loss.backward()
    opt.step()
    return ema(baseline, reward, taken)

  base = GCNPolicy().to("meta")

  def loss(p, node_class, adj, target, pose_mask, goal, uniform, baseline):
    logits = functional_call(base, p, (node_class, adj, target))
    surrogate, reward, taken = episode_loss(logits, pose_mask, goal, uniform, baseline)
    return surrogate, (reward, taken)

  batched_grad = vmap(grad(loss, has_aux=True))

  def stacked_update(params, opt, task, uniform, baseline):
    """One episode and one Adam step of every agent of the stacked `params`; returns their next baselines."""
    grads, (reward, taken) = batched_grad(
      params, task["node_class"], task["adj"], task["target"], task["pose_mask"], task["goal"], uniform, baseline
    )
    for k, p in params.items():
      p.grad = grads[k]
    opt.step()
    return ema(baseline, reward, taken)

  return TorchModel(GCNPolicy, episode_loss, update, stacked_update)


def torch_peers(cfg: KeysConfig, spec: SceneSpec, pools: env.KeysTask, agents=None, seed: int = 0):
  """(loop(episodes_per_agent), vmapped(episodes_per_agent)): the same training in PyTorch, of the agents with
  ids `agents` (default: all; a worker process trains its share). Modules, optimisers and stacked parameters are
  made here, once; each call trains on from where the last one stopped."""
  import torch
  from torch.func import stack_module_state

  parts = torch_model(cfg, spec, pools.n_pose)
  agents = list(range(cfg.agents) if agents is None else agents)
  pool = {
    k: torch.from_numpy(np.array(getattr(pools, k))) for k in ("node_class", "adj", "pose_mask", "goal", "target")
  }
  n_maps = pool["target"].shape[1]
  generator = torch.Generator().manual_seed(seed)  # one stream for both peers' maps and pick noise

  def sample(model):
    """One episode's map (from the agent's model's pool) and uniform noise for its picks."""
    i = int(torch.randint(n_maps, (), generator=generator))
    task = {k: v[model, i] for k, v in pool.items()}
    return task, torch.rand(task["adj"].shape[0], generator=generator).clamp_min(1e-12)

  # every agent's module, optimiser and baseline made once: the timed calls below only train (continuing)
  nets = {a: parts.policy() for a in agents}
  trained = {
    a: (net, torch_adam(net.parameters(), cfg.lr, TORCH_ADAM["loop"]), torch.zeros(env.MAX_PICKS))
    for a, net in nets.items()
  }

  def loop(episodes: int):
    """The paper's setup: each agent trained on its own, one episode and one Adam step at a time."""
    for a, (net, opt, baseline) in trained.items():
      for _ in range(episodes):
        baseline = parts.update(net, opt, *sample(a // cfg.inits), baseline)
      trained[a] = (net, opt, baseline)

  # all agents at once: stacked parameters, torch.func.vmap of grad of functional_call, one Adam (elementwise,
  # so per agent) over the stacked tensors
  params, _ = stack_module_state([parts.policy() for _ in agents])
  params = {k: v.detach().requires_grad_() for k, v in params.items()}
  stacked_opt = torch_adam(params.values(), cfg.lr, TORCH_ADAM["vmap"])
  models = torch.tensor(agents) // cfg.inits
  stacked_baseline = torch.zeros(len(agents), env.MAX_PICKS)

  def vmapped(episodes: int):
    """`episodes` updates of every agent at once."""
    nonlocal stacked_baseline
    for _ in range(episodes):
      idx = torch.randint(n_maps, (len(agents),), generator=generator)
      task = {k: v[models, idx] for k, v in pool.items()}
      uniform = torch.rand(task["adj"].shape[:2], generator=generator).clamp_min(1e-12)
      stacked_baseline = parts.stacked_update(params, stacked_opt, task, uniform, stacked_baseline)

  return loop, vmapped


def _torch_setup(cfg: KeysConfig, spec: SceneSpec, pools: env.KeysTask, k: int, processes: int):
  """Worker k of the multi-process PyTorch peers: the agents a ≡ k (mod processes) on one core and one thread;
  each order (peer: 'loop' | 'vmap', episodes) trains them with that peer."""
  pin(k)
  import torch

  torch.set_num_threads(1)
  peers = dict(zip(("loop", "vmap"), torch_peers(cfg, spec, pools, range(k, cfg.agents, processes), seed=k)))
  return lambda order: peers[order[0]](order[1])


def torch_calls(cfg: KeysConfig, spec: SceneSpec, pools: env.KeysTask, processes: int):
  """(loop, vmapped, close, threads per process): the PyTorch peers in this process on every core, or split
  over `processes` single-threaded worker processes, as jaxnav's agents over host devices."""
  if processes == 1:
    import torch

    torch.set_num_threads(os.cpu_count() or 1)
    return *torch_peers(cfg, spec, pools), lambda: None, torch.get_num_threads()
  host_pools = jax.tree_util.tree_map(np.asarray, pools)  # the very maps jaxnav trains on, not a key to redraw
  workers = Workers(_torch_setup, [(cfg, spec, host_pools, k, processes) for k in range(processes)])
  return (lambda e: workers.run(("loop", e))), (lambda e: workers.run(("vmap", e))), workers.close, 1


def run(args) -> dict:
  spec = load_spec(args.spec)
  cfg = KeysConfig(models=args.models, inits=args.inits, episodes_per_update=1)
  pools = make_pools(cfg, spec, args.maps, jax.random.key(0))
  n_nodes, n_pose = int(pools.adj.shape[-1]), pools.n_pose
  flops = network_flops(spec, n_pose, n_nodes - n_pose)
  params = jax.vmap(lambda k: policy.init(k, semantics.class_vectors(spec)[0].shape[1]))(
    jax.random.split(jax.random.key(1), cfg.agents)
  )

  devices = jax.devices()
  if len(devices) > 1:  # data parallel: the agent axis split over a 1-D mesh of host devices
    if cfg.agents % len(devices):
      raise SystemExit(f"bench: {cfg.agents} agents are not divisible by the {len(devices)} devices")
    mesh = jax.sharding.Mesh(np.array(devices), ("agents",))
    params = jax.device_put(params, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("agents")))
  train = make_jax_train(cfg, spec, pools, args.episodes)
  t = time.perf_counter()
  compiled = train.lower(params, jax.random.key(2)).compile()
  compile_s = time.perf_counter() - t
  jax.block_until_ready(compiled(params, jax.random.key(2)))  # warm-up
  n = 2048  # the machine's matmul peak through the same XLA backend
  a = jax.random.normal(jax.random.key(4), (n, n))
  matmul = jax.jit(lambda x: x @ x)
  jax.block_until_ready(matmul(a))

  # what each round times: (name, call, work); rounds alternate them so that the host's drift hits all alike
  timed = [
    ("jaxnav", lambda: jax.block_until_ready(compiled(params, jax.random.key(3))), cfg.agents * args.episodes),
    ("matmul", lambda: jax.block_until_ready(matmul(a)), 2 * n**3 / 1e9),
  ]
  try:
    import torch
  except ImportError:
    torch = None
  close_torch = lambda: None
  try:
    if torch is not None:
      loop, vmapped, close_torch, torch_threads = torch_calls(cfg, spec, pools, args.devices)
      loop(1)  # warm-up; torch.func reaches its steady rate after some tens of updates
      vmapped(2 * args.torch_vmap_episodes)
      timed += [
        ("torch_loop", lambda: loop(args.torch_loop_episodes), cfg.agents * args.torch_loop_episodes),
        ("torch_vmap", lambda: vmapped(args.torch_vmap_episodes), cfg.agents * args.torch_vmap_episodes),
      ]
    rates = interleaved_rates(timed, args.repeats)
  finally:
    close_torch()
  median = {name: statistics.median(r) for name, r in rates.items()}

  result = {
    "benchmark": "keys",
    "agents": cfg.agents,
    "devices": len(devices),
    "jaxnav_episodes_per_s": round(median["jaxnav"]),
    "jaxnav_compile_s": round(compile_s, 2),
    "jaxnav_episodes_per_agent": args.episodes,
    "jaxnav_rates": [round(r) for r in rates["jaxnav"]],
    "network_gflop_per_episode": round(flops / 1e9, 5),
    "map_nodes": n_nodes,
    "map_pose_nodes": n_pose,
    "jaxnav_network_gflop_per_s": round(median["jaxnav"] * flops / 1e9, 2),
    "matmul_peak_gflop_per_s": round(median["matmul"], 1),
    "matmul_peak_fraction": round(median["jaxnav"] * flops / 1e9 / median["matmul"], 4),
    "note": f"{args.repeats} rounds, each timing every implementation in turn; medians over rounds, ratios "
    "the median of the rounds' ratios",
  }
  if torch is None:
    result["torch"] = "not installed: pip install torch (bench-only) to add the PyTorch columns"
    return result

  result.update(
    {
      "torch_loop_episodes_per_s": round(median["torch_loop"], 1),
      "torch_vmap_episodes_per_s": round(median["torch_vmap"], 1),
      "ratio_loop": round(median_ratio(rates["jaxnav"], rates["torch_loop"]), 1),
      "ratio_vmap": round(median_ratio(rates["jaxnav"], rates["torch_vmap"]), 2),
      "torch_loop_rates": [round(r, 1) for r in rates["torch_loop"]],
      "torch_vmap_rates": [round(r, 1) for r in rates["torch_vmap"]],
      "torch_loop_episodes_per_agent": args.torch_loop_episodes,
      "torch_vmap_episodes_per_agent": args.torch_vmap_episodes,
      "torch_processes": args.devices,
      "torch_threads": torch_threads,
      "torch_adam": TORCH_ADAM,
      "torch": torch.__version__,
    }
  )
  return result
