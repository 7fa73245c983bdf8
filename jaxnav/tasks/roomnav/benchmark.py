"""The frozen RoomNav benchmark (BRM's task): episodes stratified by the doors between the spawn room and the nearest
target room, a fixed number per door bin, each house stored as data (jaxnav.frozen) with its bin, the bins' shares of
all houses (the overall figure's weights) and the metres to the target room; a roomnav run's four high-level
policies (random, the pure sub-policy, BRM, the LSTM controller) scored on them at every horizon."""

import dataclasses
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import frozen
from jaxnav.checkpoint import CheckpointError
from jaxnav.envs.objnav import EnvParams
from jaxnav.envs.roomnav import RoomNav
from jaxnav.spec import SceneSpec, SpecError, load_spec, with_horizon
from jaxnav.splits import ROOT, seed_keys
from jaxnav.tasks.roomnav import brm, guided
from jaxnav.tasks.roomnav import episodes as room_episodes
from jaxnav.tasks.roomnav import evaluate as room_eval
from jaxnav.tasks.roomnav.config import door_labels
from jaxnav.tasks.roomnav.run import load as load_run
from jaxnav.tasks.roomnav.run import nets


@dataclasses.dataclass(frozen=True)
class Protocol:
  """A versioned RoomNav benchmark: where its houses came from (to freeze and check them only), the door bins and
  episodes per bin, the horizons scored and BRM's exploration steps N."""

  name: str
  spec: str = "default"
  ruleset: str = "keys"
  splits: tuple = (("val", 2_000_000), ("test", 3_000_000))  # (split, first layout seed)
  per_bin: int = 200  # episodes per door bin
  door_bins: tuple = (1, 2, 3)  # lower edges: 1 door, 2 doors, 3 or more
  horizons: tuple = (300, 500, 1000)  # H: success within this many env steps (BRM's Fig. 2)
  distance_bins: tuple = (0.0, 4.0, 8.0, 12.0, 16.0, 24.0)  # metres to the target room, success by distance
  exploration_steps: int = 30  # N: env steps a sub-policy runs before the high level decides again
  key: int = 0  # the seed of the policies' sampled actions

  @property
  def horizon(self) -> int:
    return max(self.horizons)


ROOMNAV_V1 = Protocol("roomnav-v1")
PROTOCOLS = {ROOMNAV_V1.name: ROOMNAV_V1}
SUCCESS = "the robot stands in a room of the target type (no Done action), within H env steps"
FACTS = ("doors", "bin", "metres")


class EpisodeSet(NamedTuple):
  """One split of a RoomNav benchmark, as stored."""

  tasks: EnvParams  # (E, ...) houses, spawns and target room types, bin by bin
  doors: np.ndarray  # (E,) doors from the spawn room to the nearest target room
  which: np.ndarray  # (E,) each episode's door bin
  metres: np.ndarray  # (E,) metres from the spawn to the nearest target room
  share: np.ndarray  # (B,) each bin's share of all houses drawn (the overall figure's weights)
  layout_seeds: np.ndarray  # (E,)
  spec: SceneSpec  # the frozen spec, cut at the longest horizon
  protocol: Protocol


def freeze(protocol: Protocol, root: Path = frozen.FILES) -> Path:
  """Writes root/<name>/ (frozen.building, write_split, write_manifest): every split's stratified episodes, each bin
  full; SpecError if the houses leave one short. Refuses to overwrite."""
  with frozen.building(protocol.name, protocol.spec, root) as out:
    spec = with_horizon(load_spec(protocol.spec), protocol.horizon)
    env = RoomNav(spec, spec.ruleset(protocol.ruleset))
    splits = {}
    for split, first in protocol.splits:
      test = room_episodes.stratified(env, first, protocol.per_bin, list(protocol.door_bins))
      counts = np.bincount(test.which, minlength=len(protocol.door_bins))
      if counts.min() < protocol.per_bin:
        raise SpecError(f"{protocol.name} {split}: door bins filled only {counts.tolist()} of {protocol.per_bin}")
      metres = np.asarray(jax.jit(lambda t: guided.spawn_metres(spec, t))(test.tasks))
      arrays = {
        **frozen.flat(test.tasks),
        "facts.doors": np.asarray(test.doors),
        "facts.bin": np.asarray(test.which),
        "facts.metres": metres,
        "share": np.asarray(test.share, np.float64),
        "layout_seed": np.asarray(test.seeds, np.int64),
      }
      splits[split] = {
        "episodes": int(test.which.size),
        "per_bin": protocol.per_bin,
        "first_layout_seed": first,
        "houses_drawn": int(test.drawn),
        "bin_share": np.round(test.share, 4).tolist(),
        **frozen.write_split(out, split, arrays),
      }
      print(f"[freeze] {protocol.name} {split}: {counts.tolist()} episodes per door bin, from {test.drawn} houses")
    entries = {"name": protocol.name, "task": "roomnav", "protocol": dataclasses.asdict(protocol)}
    entries |= {"horizon": protocol.horizon, "success": SUCCESS}
    frozen.write_manifest(out, {**entries, "splits": splits, "layout_root_key": ROOT})
  return Path(root) / protocol.name


def load(name: str, split: str = "test", root: Path = frozen.FILES) -> EpisodeSet:
  """A split of a frozen RoomNav benchmark, checked against its manifest's hashes."""
  arrays, spec, m = frozen.read_split(name, split, root)
  facts = [arrays[f"facts.{k}"] for k in FACTS]
  return EpisodeSet(
    frozen.unflat(arrays), *facts, arrays["share"], arrays["layout_seed"], spec, frozen.protocol_of(Protocol, m)
  )


def regenerate(name: str, split: str, count: int | None = None, root: Path = frozen.FILES) -> dict:
  """Today's generator and built-in spec against the stored houses (objnav's benchmark.regenerate, for RoomNav)."""
  stored = load(name, split, root)
  spec = with_horizon(load_spec(stored.protocol.spec), stored.protocol.horizon)
  env = RoomNav(spec, spec.ruleset(stored.protocol.ruleset))
  report = frozen.compare(stored.tasks, jax.jit(jax.vmap(env.sample_params))(seed_keys(stored.layout_seeds[:count])))
  return {**report, "spec_changed": not frozen.same_world(spec, stored.spec)}


def results_row(name: str, split: str, agent: str, outcome: guided.Outcome, episodes: EpisodeSet, **extra) -> dict:
  """One JSON results row: success within each H (overall: the bins weighted by their share; 95 % intervals over
  the seeds' means, or over episodes for one seed) and per door bin, success by distance, each episode's step of
  arrival per seed (H + 1: never)."""
  p = episodes.protocol
  scored = room_eval.score(outcome, p.horizons, episodes.which, episodes.share, episodes.metres, p.distance_bins)
  steps = np.asarray(outcome.steps)
  metrics = {}
  for h in p.horizons:
    metrics[f"success_H{h}"], metrics[f"success_H{h}_ci"] = scored[f"H{h}"]["success"], scored[f"H{h}"]["success_ci"]
  return frozen.row(
    name,
    split,
    agent,
    "sampled",
    steps.shape,
    metrics,
    by_doors={f"H{h}": scored[f"H{h}"]["by_doors"] for h in p.horizons},
    by_distance=scored["by_distance"],
    outcomes={"steps": steps.tolist()},
    **extra,
  )


def score_run(path: Path, name: str, split: str = "test", mode: str = "sampled", spec=None, **extra) -> list:
  """Results rows of a roomnav run's four high-level policies (each with the run's sub-policy, all its seeds) at
  the benchmark's N on `split`; actions are sampled, at both levels, as they were trained."""
  if mode != "sampled":
    raise SpecError(f"{name}: RoomNav's policies act as they were trained, sampling (not --policy {mode})")
  episodes = load(name, split)
  spec = frozen.checked_spec(path, spec, episodes.spec, name)
  cfg, trained, _ = load_run(Path(path), spec)
  env = RoomNav(episodes.spec, generator=frozen.stored_only)
  sub_net, ctrl_net = nets(cfg, env)
  play = jax.jit(jax.vmap(guided.make_play(env, sub_net, ctrl_net), (0, 0, 0, None, 0, None, None)))
  seeds = jax.tree_util.tree_leaves(trained["subpolicy"])[0].shape[0]
  if not seeds:
    raise CheckpointError(f"{path}: no trained seeds")
  keys = frozen.seed_keys(episodes.protocol.key, seeds)
  models = brm.Model(**{k: jnp.asarray(v) for k, v in trained["model"].items()})
  tasks = jax.tree_util.tree_map(jnp.asarray, episodes.tasks)
  rows = []
  for policy, agent in enumerate(guided.POLICIES):
    outcome, _ = play(
      trained["subpolicy"], trained["controller"], models, tasks, keys, policy, episodes.protocol.exploration_steps
    )
    rows.append(results_row(name, split, agent, jax.tree_util.tree_map(np.asarray, outcome), episodes, **extra))
  return rows


def table(rows: list, name: str) -> str:
  """The RoomNav benchmark's results table (markdown): success within each H, and per door bin at the longest."""
  m = frozen.manifest(name)
  p = frozen.protocol_of(Protocol, m)
  counts = ", ".join(f"{s}: {v['episodes']} episodes ({v['per_bin']} per door bin)" for s, v in m["splits"].items())
  labels = door_labels(p.door_bins)
  head = [f"success H{h}" for h in p.horizons] + [f"{d}, H{p.horizon}" for d in labels]
  lines = [
    f"# {name}",
    "",
    f"{counts}; success: {m['success']}; the overall figure weights each door bin by its share of all houses "
    f"({', '.join(f'{s:.2f}' for s in m['splits']['test']['bin_share'])} on test); N = {p.exploration_steps}. 95 % "
    "intervals over training seeds where a row has several, else over episodes. Generated by `python -m "
    "jaxnav.benchmark table` from the rows beside this file.",
    "",
    "| agent | split | seeds | " + " | ".join(head) + " | code | command |",
    "|---|---|---|" + "---|" * len(head) + "---|---|",
  ]
  for r in sorted(rows, key=lambda r: (r["split"], -r["metrics"][f"success_H{p.horizon}"])):
    cells = [frozen.cell(r["metrics"][f"success_H{h}"], r["metrics"][f"success_H{h}_ci"]) for h in p.horizons]
    cells += [frozen.cell(b["mean"], b["ci"]) for b in r["by_doors"][f"H{p.horizon}"]]
    lines.append(
      f"| {r['agent']} | {r['split']} | {r['seeds']} | "
      + " | ".join(cells)
      + f" | {frozen.short(r['code'])} | `{r.get('command', '')}` |"
    )
  return "\n".join(lines) + "\n"
