"""`python -m jaxnav.bench keys`: keys-study training, jaxnav's vmapped agents vs PyTorch (a loop, torch.func).

Every implementation trains `agents` independent keys-study agents (GCN policy, 10 picks without repeats, REINFORCE
with γ = 0, a moving-average baseline per pick and an entropy bonus, one Adam update per episode) on the same
pre-sampled maps: each agent draws its episodes from the maps of its placement model. torch is optional.
"""
import math
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import optim, semantics
from jaxnav.bench.timing import interleaved_rates, median_ratio
from jaxnav.spec import SceneSpec, load_spec
from jaxnav.tasks.keys import env
from jaxnav.tasks.keys import policy
from jaxnav.tasks.keys.config import KeysConfig, held_out
from jaxnav.tasks.keys.study import agent_rules, make_agent_update


def make_pools(cfg: KeysConfig, spec: SceneSpec, maps: int, key) -> env.KeysTask:
  """(M, maps) tasks: `maps` episodes (house, objects, target) of each placement model."""
  rules = agent_rules(spec, cfg)[::cfg.inits]  # one row per model
  targets = jnp.asarray(~held_out(spec, cfg.splits))
  sample = jax.vmap(jax.vmap(lambda k, r: env.sample_task(k, spec, r, targets), (0, None)))
  return jax.jit(sample)(jax.random.split(key, (cfg.models, maps)), rules)


def network_flops(spec: SceneSpec, n_pose: int, n_landmark: int) -> float:
  """Matmul flops (2·m·n·k each) of one episode as tasks.keys.policy computes it — vocabulary and target projections,
  Â[pose, landmark] (YΘ), the head on pose nodes with f1's target half once — forward plus a backward counted
  as twice the forward."""
  d, h = semantics.class_vectors(spec)[0].shape[1], policy.HIDDEN
  forward = 2 * (spec.num_furniture * d * h + d * h + n_pose * n_landmark * h + h * 64
                 + n_pose * (h * 64 + 64 * 32 + 32))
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
def torch_peers(cfg: KeysConfig, spec: SceneSpec, pools: env.KeysTask):
  """(loop(episodes_per_agent), vmapped(episodes_per_agent)): the same training in PyTorch, written as a PyTorch
  user would (nn.Module + torch.optim; torch.func for the vectorised one). Modules, optimisers and stacked
  parameters are made here, once; each call trains on from where the last one stopped."""
  import torch
  from torch import nn
  from torch.func import functional_call, grad, stack_module_state, vmap

  furniture_vec, target_vec = (torch.from_numpy(np.asarray(v)) for v in semantics.class_vectors(spec))
  pool = {k: torch.from_numpy(np.array(getattr(pools, k))) for k in ("node_class", "adj", "pose_mask", "goal",
                                                                       "target")}
  n_maps = pool["target"].shape[1]
  n_pose = pools.n_pose
  k_picks = env.MAX_PICKS

  class GCNPolicy(nn.Module):
    def __init__(self):
      super().__init__()
      d, h = furniture_vec.shape[1], policy.HIDDEN
      self.theta = nn.Parameter(torch.empty(d, h))
      nn.init.xavier_uniform_(self.theta)
      self.head = nn.Sequential(nn.Linear(2 * h, 64), nn.ReLU(), nn.Linear(64, 32), nn.ReLU(), nn.Linear(32, 1))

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
      h = torch.relu(z @ first.weight[:, :policy.HIDDEN].T
                     + (z_target @ first.weight[:, policy.HIDDEN:].T + first.bias))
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

  generator = torch.Generator().manual_seed(0)  # one stream for both peers' maps and pick noise

  def sample(model):
    """One episode's map (from the agent's model's pool) and uniform noise for its picks."""
    i = int(torch.randint(n_maps, (), generator=generator))
    task = {k: v[model, i] for k, v in pool.items()}
    return task, torch.rand(task["adj"].shape[0], generator=generator).clamp_min(1e-12)

  # every agent's module, optimiser and baseline made once: the timed calls below only train (continuing)
  agents = [(policy, torch.optim.Adam(policy.parameters(), lr=cfg.lr), torch.zeros(k_picks))
            for policy in (GCNPolicy() for _ in range(cfg.agents))]

  def loop(episodes: int):
    """The paper's setup: each agent trained on its own, one episode and one Adam step at a time."""
    for a, (policy, opt, baseline) in enumerate(agents):
      for _ in range(episodes):
        task, uniform = sample(a // cfg.inits)
        logits = policy(task["node_class"], task["adj"], task["target"])
        loss, reward, taken = episode_loss(logits, task["pose_mask"], task["goal"], uniform, baseline)
        opt.zero_grad()
        loss.backward()
        opt.step()
        baseline = ema(baseline, reward, taken)
      agents[a] = (policy, opt, baseline)

  # all agents at once: stacked parameters, torch.func.vmap of grad of functional_call, one Adam (elementwise,
  # so per agent) over the stacked tensors
  params, _ = stack_module_state([GCNPolicy() for _ in range(cfg.agents)])
  params = {k: v.detach().requires_grad_() for k, v in params.items()}
  stacked_opt = torch.optim.Adam(params.values(), lr=cfg.lr)
  base = GCNPolicy().to("meta")
  models = torch.arange(cfg.agents) // cfg.inits

  def loss(p, node_class, adj, target, pose_mask, goal, uniform, baseline):
    logits = functional_call(base, p, (node_class, adj, target))
    surrogate, reward, taken = episode_loss(logits, pose_mask, goal, uniform, baseline)
    return surrogate, (reward, taken)

  batched_grad = vmap(grad(loss, has_aux=True))
  stacked_baseline = torch.zeros(cfg.agents, k_picks)

  def vmapped(episodes: int):
    """`episodes` updates of every agent at once."""
    nonlocal stacked_baseline
    for _ in range(episodes):
      idx = torch.randint(n_maps, (cfg.agents,), generator=generator)
      task = {k: v[models, idx] for k, v in pool.items()}
      uniform = torch.rand(task["adj"].shape[:2], generator=generator).clamp_min(1e-12)
      grads, (reward, taken) = batched_grad(params, task["node_class"], task["adj"], task["target"],
                                            task["pose_mask"], task["goal"], uniform, stacked_baseline)
      for k, p in params.items():
        p.grad = grads[k]
      stacked_opt.step()
      stacked_baseline = ema(stacked_baseline, reward, taken)
  return loop, vmapped


def run(args) -> dict:
  spec = load_spec(args.spec)
  cfg = KeysConfig(models=args.models, inits=args.inits, episodes_per_update=1)
  pools = make_pools(cfg, spec, args.maps, jax.random.key(0))
  n_nodes, n_pose = int(pools.adj.shape[-1]), pools.n_pose
  flops = network_flops(spec, n_pose, n_nodes - n_pose)
  params = jax.vmap(lambda k: policy.init(k, semantics.class_vectors(spec)[0].shape[1]))(
      jax.random.split(jax.random.key(1), cfg.agents))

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
  timed = [("jaxnav", lambda: jax.block_until_ready(compiled(params, jax.random.key(3))), cfg.agents * args.episodes),
           ("matmul", lambda: jax.block_until_ready(matmul(a)), 2 * n ** 3 / 1e9)]
  try:
    import torch
  except ImportError:
    torch = None
  if torch is not None:
    torch.set_num_threads(os.cpu_count() or 1)
    loop, vmapped = torch_peers(cfg, spec, pools)
    loop(1)  # warm-up; torch.func reaches its steady rate after some tens of updates
    vmapped(2 * args.torch_vmap_episodes)
    timed += [("torch_loop", lambda: loop(args.torch_loop_episodes), cfg.agents * args.torch_loop_episodes),
              ("torch_vmap", lambda: vmapped(args.torch_vmap_episodes), cfg.agents * args.torch_vmap_episodes)]
  rates = interleaved_rates(timed, args.repeats)
  median = {name: statistics.median(r) for name, r in rates.items()}

  result = {
      "benchmark": "keys", "agents": cfg.agents, "devices": len(devices),
      "jaxnav_episodes_per_s": round(median["jaxnav"]), "jaxnav_compile_s": round(compile_s, 2),
      "jaxnav_episodes_per_agent": args.episodes, "jaxnav_rates": [round(r) for r in rates["jaxnav"]],
      "network_gflop_per_episode": round(flops / 1e9, 5), "map_nodes": n_nodes, "map_pose_nodes": n_pose,
      "jaxnav_network_gflop_per_s": round(median["jaxnav"] * flops / 1e9, 2),
      "matmul_peak_gflop_per_s": round(median["matmul"], 1),
      "matmul_peak_fraction": round(median["jaxnav"] * flops / 1e9 / median["matmul"], 4),
      "note": f"{args.repeats} rounds, each timing every implementation in turn; medians over rounds, ratios "
              "the median of the rounds' ratios",
  }
  if torch is None:
    result["torch"] = "not installed: pip install torch (bench-only) to add the PyTorch columns"
    return result

  result.update({
      "torch_loop_episodes_per_s": round(median["torch_loop"], 1),
      "torch_vmap_episodes_per_s": round(median["torch_vmap"], 1),
      "ratio_loop": round(median_ratio(rates["jaxnav"], rates["torch_loop"]), 1),
      "ratio_vmap": round(median_ratio(rates["jaxnav"], rates["torch_vmap"]), 2),
      "torch_loop_rates": [round(r, 1) for r in rates["torch_loop"]],
      "torch_vmap_rates": [round(r, 1) for r in rates["torch_vmap"]],
      "torch_loop_episodes_per_agent": args.torch_loop_episodes,
      "torch_vmap_episodes_per_agent": args.torch_vmap_episodes,
      "torch_threads": torch.get_num_threads(), "torch": torch.__version__,
  })
  return result
