"""The frozen ObjectNav benchmarks: episode sets with each house stored as data (the Layout and geom arrays, not a
seed), its spawn, target, distance to success and layout seed, one compressed file per split under a versioned
name beside a manifest of content hashes and the spec the houses were built in (loading needs no generator); and
scoring on them: a jaxnav run's agents, or any Python callable (a jitted JAX function, an SB3 model's predict)
handed gymnasium's observations, played on the stored episodes in MJX, as JSON results rows and a table."""

import dataclasses
from pathlib import Path
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import frozen
from jaxnav.checkpoint import CheckpointError
from jaxnav.envs.objnav import ACTIONS, EnvParams, ObjectNav
from jaxnav.spec import SceneSpec, SpecError, load_spec, with_horizon
from jaxnav.splits import HELD_OUT_TARGETS, ROOT, held_out, navigable_order, seed_keys, seeded_tasks
from jaxnav.tasks.objnav import evaluate as ev
from jaxnav.tasks.objnav.run import load as load_run
from jaxnav.tasks.objnav.trainer import make_net
from jaxnav.wrappers.gym import to_numpy

FACTS = ("optimal_metres", "optimal_steps", "room")  # evaluate.episode_facts, stored beside each house


@dataclasses.dataclass(frozen=True)
class Protocol:
  """A versioned ObjectNav benchmark: where its houses came from (used to freeze and to check them only), how
  many episodes each split holds, which need a search, the horizon and how success is judged."""

  name: str
  spec: str = "default"  # the built-in spec the houses were drawn in (frozen beside them as spec.toml)
  ruleset: str = "keys"  # the placement model
  splits: tuple = (("val", 2_000_000), ("test", 3_000_000))  # (split, first layout seed): no study's houses
  episodes: int = 500  # per split
  min_moves: int = 5  # moves from the spawn to the nearest success viewpoint, at least (the target out of view)
  search_tries: int = 8  # layout seeds per episode in search of ones that qualify
  horizon: int = 200  # env steps per episode (the objnav study's evaluation horizon)
  held_out_targets: tuple = HELD_OUT_TARGETS  # never targets here: the classes jaxnav's agents hold out
  key: int = 0  # the seed of the sampled and random policies' actions


OBJNAV_V1 = Protocol("objnav-v1")
SUCCESS = "Done called with an instance of the target class in view within the sensor's visible distance"


class EpisodeSet(NamedTuple):
  """One split of a benchmark, as stored."""

  tasks: EnvParams  # (E, ...) the houses, spawns (layout.spawn) and targets
  facts: dict  # (E,) optimal_metres, optimal_steps (moves), room (the type of the target's room)
  layout_seeds: np.ndarray  # (E,) the seed each house was drawn from (regenerate's check)
  spec: SceneSpec  # the frozen spec, cut at the protocol's horizon
  key: int  # the seed of the sampled and random policies' actions


def draw(protocol: Protocol, split: str):
  """(tasks (E, ...), layout seeds (E,), spec) of a split drawn by today's generator: the first `episodes` layout
  seeds from the split's first whose task needs a search; SpecError if too few do."""
  spec = with_horizon(load_spec(protocol.spec), protocol.horizon)
  env = ObjectNav(spec, spec.ruleset(protocol.ruleset))
  allowed = ~held_out(spec, protocol.held_out_targets)
  first, n = dict(protocol.splits)[split], protocol.episodes

  @jax.jit
  def search():
    drawn = seeded_tasks(env, first, n * protocol.search_tries, allowed)
    order, ok = navigable_order(env, drawn, n, protocol.min_moves)
    return jax.tree_util.tree_map(lambda x: x[order], drawn), first + order, ok

  tasks, seeds, ok = search()
  if not np.asarray(ok).all():
    raise SpecError(f"{protocol.name} {split}: only {int(np.sum(ok))} of {n} episodes need a search")
  return tasks, np.asarray(seeds, np.int64), spec


def freeze(protocol: Protocol, root: Path = frozen.FILES) -> Path:
  """Writes root/<name>/: <split>.npz per split (every house leaf, its facts and layout seed), spec.toml and
  manifest.json (protocol, counts, hashes, sizes, the code that drew them). Refuses to overwrite."""
  splits = {}
  with frozen.building(protocol.name, protocol.spec, root) as out:
    for split, first in protocol.splits:
      tasks, seeds, spec = draw(protocol, split)
      facts = ev.episode_facts(ObjectNav(spec, generator=frozen.stored_only), tasks)
      arrays = {**frozen.flat(tasks), **{f"facts.{k}": np.asarray(v) for k, v in facts.items()}, "layout_seed": seeds}
      splits[split] = {
        "episodes": int(seeds.size),
        "first_layout_seed": first,
        "layout_seeds_searched": protocol.episodes * protocol.search_tries,
        **frozen.write_split(out, split, arrays),
        "moves_to_success": ev.distance_summary(facts, np.ones(seeds.size, bool)),
      }
      print(f"[freeze] {protocol.name} {split}: {ev.distance_line(splits[split]['moves_to_success'])}", flush=True)
    targets = [t for t, h in zip(spec.target_names, held_out(spec, protocol.held_out_targets)) if not h]
    entries = {"name": protocol.name, "task": "objnav", "protocol": dataclasses.asdict(protocol)}
    entries |= {"horizon": protocol.horizon, "success": SUCCESS, "targets": targets}
    frozen.write_manifest(out, {**entries, "splits": splits, "layout_root_key": ROOT})
  return Path(root) / protocol.name


def load(name: str, split: str = "test", root: Path = frozen.FILES) -> EpisodeSet:
  """A split of a frozen benchmark, checked against its manifest's hashes; SpecError naming what differs."""
  arrays, spec, m = frozen.read_split(name, split, root)
  facts = {k: arrays[f"facts.{k}"] for k in FACTS}
  return EpisodeSet(frozen.unflat(arrays), facts, arrays["layout_seed"], spec, m["protocol"]["key"])


def env_of(episodes: EpisodeSet) -> ObjectNav:
  """The env that plays a benchmark's stored houses: SAVN's Done success, no house generator."""
  return ObjectNav(episodes.spec, generator=frozen.stored_only)


def regenerate(name: str, split: str, count: int | None = None, root: Path = frozen.FILES) -> dict:
  """Today's generator and built-in spec against the stored houses: the first `count` episodes (None: all) redrawn
  from their recorded layout seeds (frozen.compare's report, and "spec_changed": whether today's spec builds other
  houses): a generator change is reported, the benchmark keeps its stored houses either way."""
  protocol, stored = frozen.protocol_of(Protocol, frozen.manifest(name, root)), load(name, split, root)
  spec = with_horizon(load_spec(protocol.spec), protocol.horizon)
  env = ObjectNav(spec, spec.ruleset(protocol.ruleset))
  allowed = ~held_out(spec, protocol.held_out_targets)
  keys = seed_keys(stored.layout_seeds[:count])
  report = frozen.compare(stored.tasks, jax.jit(jax.vmap(lambda k: env.sample_params(k, allowed)))(keys))
  return {**report, "spec_changed": not frozen.same_world(spec, stored.spec)}


PROTOCOLS = {OBJNAV_V1.name: OBJNAV_V1}  # what `python -m jaxnav.benchmark freeze` can draw
METRICS = ("success", "spl", "soft_spl", "to_success", "false_stop", "length")  # the table's, each with its `_ci`


@dataclasses.dataclass
class HostPolicy:
  """A callable policy as a network of evaluate.play's shape: each step hands the host the batch of observations
  (jax.pure_callback) and the actions come back as one-hot logits. `policy(obs) -> action` takes one env's
  observation in gymnasium's format (ObjectNav-v0's observation space); `batched`: the whole batch's (E, ...) at
  once -> (E,) actions (as SB3's `model.predict` does)."""

  policy: Callable
  batched: bool = False
  num_actions: int = len(ACTIONS)
  error: str | None = None  # the first bad action, raised once the episodes are played

  def initial_carry(self, shape):
    return jnp.zeros(shape, jnp.int32)

  def apply(self, params, carry, obs, prev):
    out = jax.ShapeDtypeStruct(prev.shape, jnp.int32)
    actions = jax.pure_callback(self.act, out, obs, vmap_method="sequential")
    return carry, jax.nn.one_hot(actions, self.num_actions), jnp.zeros(prev.shape)

  def act(self, obs) -> np.ndarray:
    batch = to_numpy(obs)
    n = batch["depth"].shape[0]
    if self.batched:
      actions = self.policy(batch)
    else:
      actions = [self.policy({k: v[i] if k != "target" else int(v[i]) for k, v in batch.items()}) for i in range(n)]
    actions = np.asarray(actions)
    if actions.size not in (1, n) or not np.issubdtype(actions.dtype, np.number):
      self.error = self.error or f"the policy returned {actions.shape} {actions.dtype} for {n} observations"
      return np.zeros(n, np.int32)
    actions = np.broadcast_to(actions.reshape(-1), (n,))
    bad = (actions < 0) | (actions >= self.num_actions) | (actions != np.round(actions))
    if bad.any() and self.error is None:
      self.error = f"the policy returned action {actions[bad][0]}; actions are 0..{self.num_actions - 1} {ACTIONS}"
    return np.where(bad, 0, actions).astype(np.int32)


class Uniform(NamedTuple):
  """The random policy's network: zero logits, whatever it sees (the random mode draws uniformly from them)."""

  num_actions: int = len(ACTIONS)

  def initial_carry(self, shape):
    return jnp.zeros(shape, jnp.int32)

  def apply(self, params, carry, obs, prev):
    return carry, jnp.zeros(prev.shape + (self.num_actions,)), jnp.zeros(prev.shape)


def play(episodes: EpisodeSet, net, params, mode: str) -> ev.Episodes:
  """Episodes (S, E) of the network (params (S, ...)) on every stored episode, actions by `mode` (evaluate.MODES);
  seed s's sampled actions drawn from fold_in(key(the protocol's key), s)."""
  seeds = jax.tree_util.tree_leaves(params)[0].shape[0]
  keys = frozen.seed_keys(episodes.key, seeds)
  tasks = jax.tree_util.tree_map(jnp.asarray, episodes.tasks)
  return ev.make_play(env_of(episodes), net)(params, tasks, keys, ev.MODES.index(mode))


def results_row(name: str, split: str, agent: str, mode: str, played: ev.Episodes, episodes: EpisodeSet, **extra):
  """One JSON results row (frozen.row): the field's metrics with 95 % intervals (over the seeds' means with several
  seeds, else over episodes), by distance, each episode's outcome per seed (for paired comparisons between rows);
  `extra` (source, command) as given."""
  scored = ev.score(played, episodes.facts)
  success = np.asarray(played.success)
  return frozen.row(
    name,
    split,
    agent,
    mode,
    success.shape,
    {k: scored[k] for m in METRICS for k in (m, f"{m}_ci")},
    by_distance=scored["by_distance"],
    per_seed=scored["per_seed"],
    outcomes={
      "success": ["".join("1" if s else "0" for s in row) for row in success],
      "steps": np.asarray(played.steps).tolist(),
    },
    **extra,
  )


def evaluate(policy: Callable, name: str, split: str = "test", batched: bool = False, agent: str = "callable", **extra):
  """The results row of a callable policy (see HostPolicy) on benchmark `name`'s `split`; ValueError naming a bad
  action."""
  episodes = load(name, split)
  net = HostPolicy(policy, batched)
  played = play(episodes, net, jnp.zeros((1,)), "greedy")
  if net.error:
    raise ValueError(net.error)
  return results_row(name, split, agent, "greedy", played, episodes, **extra)


def random_row(name: str, split: str = "test", **extra) -> dict:
  """The uniform random policy's results row (its actions drawn from the protocol's key: the same every run)."""
  episodes = load(name, split)
  played = play(episodes, Uniform(), jnp.zeros((1,)), "random")
  return results_row(name, split, "random", "random", played, episodes, **extra)


def score_run(path: Path, name: str, split: str = "test", mode: str = "greedy", spec=None, **extra) -> list:
  """Results rows of every agent of a jaxnav objnav run (a run directory or one checkpoint), all its seeds, on
  benchmark `name`'s `split`; CheckpointError or SpecError naming the problem."""
  episodes = load(name, split)
  spec = frozen.checked_spec(path, spec, episodes.spec, name)
  cfg, trained, _ = load_run(Path(path), spec)
  if not trained:
    raise CheckpointError(f"{path}: no trained agents")
  rows = []
  for agent, (kind, params) in trained.items():
    net = make_net(cfg.network, cfg.priors, spec, len(ACTIONS), kind)
    played = play(episodes, net, params, mode)
    rows.append(results_row(name, split, agent, mode, played, episodes, **extra))
  return rows


def table(rows: list, name: str) -> str:
  """The benchmark's results table (markdown), one line per row, by success on its split; each with its command."""
  m = frozen.manifest(name)
  counts = ", ".join(f"{s}: {v['episodes']} episodes" for s, v in m["splits"].items())
  lines = [
    f"# {name}",
    "",
    f"{counts}; success: {m['success']}; "
    f"horizon {m['protocol']['horizon']} steps; every episode at least {m['protocol']['min_moves']} moves from "
    "success, the target out of view at the spawn. 95 % intervals over training seeds where a row has several, "
    "else over episodes. Generated by `python -m jaxnav.benchmark table` from the rows beside this file.",
    "",
    "| agent | split | policy | seeds | success | SPL | Soft-SPL | metres to success | false stops | steps | code "
    "| command |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|",
  ]

  def cell(row, k, scale=100):
    return frozen.cell(row["metrics"][k], row["metrics"][f"{k}_ci"], scale)

  for r in sorted(rows, key=lambda r: (r["split"], -r["metrics"]["success"])):
    code = frozen.short(r["code"])
    lines.append(
      f"| {r['agent']} | {r['split']} | {r['policy']} | {r['seeds']} | {cell(r, 'success')} | {cell(r, 'spl')} | "
      f"{cell(r, 'soft_spl')} | {cell(r, 'to_success', 1)} | {cell(r, 'false_stop')} | {cell(r, 'length', 1)} | "
      f"{code} | `{r.get('command', '')}` |"
    )
  return "\n".join(lines) + "\n"
