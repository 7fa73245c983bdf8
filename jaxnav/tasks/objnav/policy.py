"""A trained objnav agent as a policy for one env: a run's (agent, seed) acting on gymnasium's observations."""

import json
from pathlib import Path

import jax
import jax.numpy as jnp

from jaxnav.checkpoint import CheckpointError
from jaxnav.envs.objnav import ACTIONS
from jaxnav.spec import SceneSpec
from jaxnav.splits import VALIDATION
from jaxnav.tasks.objnav.run import load
from jaxnav.tasks.objnav.trainer import make_env, make_net
from jaxnav.workflow import Policy


def validation_scores(path: Path, trained: dict, sample: bool) -> dict:
  """{agent: its seeds' validation successes} from the run's summary.json (greedy, or sampled), for the agents
  it scored per seed; {} for a run without one."""
  summary = path / "summary.json" if path.is_dir() else path.parent.parent / "summary.json"
  if not summary.is_file():
    return {}
  scores = json.loads(summary.read_text())
  rows = {n: scores.get(n + "_sampled" * sample, {}).get(VALIDATION, {}) for n in trained}
  return {n: r["per_seed"]["success"] for n, r in rows.items() if "per_seed" in r}


def choose(per_seed: dict, trained: dict, agent: str | None, seed: int | None) -> tuple[str, int]:
  """(agent, seed): the given ones, else the agent with the best mean validation success (else the run's first)
  and its best seed there (else 0)."""
  name = agent or max(per_seed, key=lambda n: sum(per_seed[n]) / len(per_seed[n]), default=next(iter(trained)))
  if seed is None:
    seed = max(range(len(per_seed[name])), key=per_seed[name].__getitem__) if name in per_seed else 0
  return name, seed


def load_policy(path: Path, spec: SceneSpec, agent: str | None = None, seed: int | None = None, sample=False):
  """The Policy of `agent` (default: the run's best on validation, else its first) at `seed` (default: that
  agent's best seed on validation, else 0); `sample` draws from pi (a PRNG key in the carry), else argmax."""
  cfg, trained, _ = load(path, spec)
  name, seed = choose(validation_scores(path, trained, sample), trained, agent, seed)
  if name not in trained:
    raise CheckpointError(f"{path}: no trained agent {name!r} (it has {', '.join(trained)})")
  kind, params = trained[name]
  seeds = jax.tree_util.tree_leaves(params)[0].shape[0]
  if not 0 <= seed < seeds:
    raise CheckpointError(f"{path}: seed {seed} is not among the run's {seeds} seeds of {name}")
  net = make_net(cfg.network, cfg.priors, spec, len(ACTIONS), kind)
  params = jax.tree_util.tree_map(lambda x: x[seed], params)
  env = make_env(cfg.scenes, spec, cfg.scenes.eval_horizon)
  like = jax.eval_shape(lambda k: env.reset(k, env.sample_params(k))[0], jax.random.key(0))  # the obs' dtypes

  @jax.jit
  def act(obs, carry):
    core, prev, key = carry
    key, k = jax.random.split(key)
    obs = {n: jnp.asarray(obs[n], like[n].dtype)[None] for n in like}  # a batch of one, as training saw it
    core, logits, _ = net.apply(params, core, obs, prev)
    action = jax.random.categorical(k, logits) if sample else jnp.argmax(logits, -1)
    return action[0], (core, action, key)

  def initial_carry(key=None):
    key = jax.random.key(0) if key is None else key
    return net.initial_carry((1,)), jnp.full(1, len(ACTIONS), jnp.int32), key

  return Policy(act, initial_carry, name, seed, "objnav")
