"""`python -m jaxnav.train --task objnav`: actor-critic agents (plain and graph-prior, under A2C or PPO) trained in
the batched MJX houses as resumable runs, then scored on the three splits beside the random policy and on the
MuJoCo C twin, the papers' orderings tested; and loading them for jaxnav.eval."""

import dataclasses
import json
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import checkpoint, devices, stats
from jaxnav.algos.on_policy import CURVES
from jaxnav.envs.objnav import ACTIONS
from jaxnav.nn.actor_critic import AGENTS, canonical_agent, input_names
from jaxnav.plots import curves_plot
from jaxnav.spec import SceneSpec
from jaxnav.splits import (
  EVAL_SPLITS,
  SPLITS,
  VALIDATION,
  held_out,
  navigable_tasks,
  optimal_steps,
  seeded_tasks,
  split_seeds,
)
from jaxnav.stats import mean_ci
from jaxnav.tasks.objnav import compare, plots
from jaxnav.tasks.objnav import evaluate as ev
from jaxnav.tasks.objnav.checks import validate
from jaxnav.tasks.objnav.config import PACKAGED_START, MetaConfig, ObjNavConfig, SavnConfig
from jaxnav.tasks.objnav.trainer import make_env, make_net, make_trainer, run_name, state_sharding, training_tasks
from jaxnav.workflow import Job, Study, read_run, rescore, resumable, save_trained


def runs(cfg: ObjNavConfig) -> list:
  """[(name, algo, agent)]: every agent under every algorithm, in the order they train."""
  agents = [canonical_agent(a) for a in cfg.agent]
  return [(run_name(algo, agent), algo, agent) for algo in cfg.algo for agent in agents]


def checkpoints(cfg: ObjNavConfig) -> list:
  return [(name, cfg) for name, _, _ in runs(cfg)]


def record_arms(cfg: ObjNavConfig, path: Path) -> None:
  """Adds to the run's config.json what each arm's network reads ("arms": {run: {algo, agent, inputs}}): every
  other setting is the one config all arms share."""
  saved = json.loads(path.read_text()) if path.exists() else {}
  arms = {n: {"algo": a, "agent": g, "inputs": input_names(g, cfg.network.target)} for n, a, g in runs(cfg)}
  path.write_text(json.dumps({**saved, "arms": arms}, indent=2) + "\n")


def train_one(cfg: ObjNavConfig, job: Job, name: str, algo: str, agent: str, key, tasks):
  """Trains every seed of one agent under one algorithm, resumably: (params (S, ...), curves, timing)."""
  trainer = make_trainer(cfg, job.spec, algo, agent=agent)
  sharding = state_sharding(job.run.devices, jax.eval_shape(trainer.init, key, tasks))
  what = (
    f"{cfg.seeds} seed(s) x {cfg.envs} envs x {cfg.updates} updates of {cfg.rollout} steps "
    f"({cfg.steps_per_seed:,} env steps per seed)"
  )
  state, curves, timing = resumable(
    job, name, cfg, trainer.init, trainer.run, key, CURVES, cfg.seeds, cfg.updates, sharding, what, args=(tasks,)
  )
  return devices.to_host(state.params), curves, {k: round(v, 2) for k, v in timing.items()}


def train_starts(sc: ObjNavConfig, job: Job, names: dict, key, k_eval):
  """The meta-learners' starts: each network's PPO training (train_one, resumably) for names {agent: resumable
  name}: ({agent: params (S, ...)}, the gate's record or None, {name: timing}, files written). With
  `sc.pilot_gate` the plain network's start is scored on validation first (pilot_gate); failing it, no other start
  trains (the record says so). The starts' curves go to start_curves.npz and .png."""
  starts, curves, timing, gate = {}, {}, {}, None
  for agent, name in names.items():
    trainer = make_trainer(sc, job.spec, "ppo", agent=agent)
    tasks = jax.jit(lambda trainer=trainer: training_tasks(trainer, sc))()
    starts[agent], curves[name], timing[name] = train_one(sc, job, name, "ppo", agent, key, tasks)
    if agent == "plain" and sc.pilot_gate:
      gate = pilot_gate(sc, job, name, agent, starts[agent], k_eval)
      if not gate["passed"]:
        break
  if not curves:
    return starts, gate, timing, []
  np.savez_compressed(job.out / "start_curves.npz", **{f"{a}.{k}": v for a, c in curves.items() for k, v in c.items()})
  curves_plot(curves, sc.envs * sc.rollout, job.out / "start_curves.png", None)
  return starts, gate, timing, ["start_curves.png", "start_curves.npz"] + (["pilot/"] if gate else [])


def start_path(start: str) -> Path:
  """The run directory (or checkpoint) a meta-learner's --start-from names: PACKAGED_START is jaxnav's own."""
  return Path(__file__).parents[2] / "weights" / start if start == PACKAGED_START else Path(start)


def check_start(cfg: SavnConfig | MetaConfig, spec: SceneSpec) -> None:
  """A meta-learner's check beside its config's (savn_run, maml_run): CheckpointError unless a --start-from it
  will load (with --start-steps 0) names a trained objnav run whose plain network and held-out targets are its."""
  if not cfg.start.start_steps and cfg.start.start_from:
    loaded_start(cfg.start.start_from, spec, cfg.network, cfg.scenes.held_out_targets, 1)


def given_starts(start: str, spec: SceneSpec, network, held_out_targets, seeds: int) -> dict:
  """A meta-learner's start without a PPO run of its own: {"plain": params (seeds, ...)} from --start-from
  (loaded_start), or {} with a note when it is '' (a fresh network)."""
  if not start:
    print(
      "[note] --start-from '' and no --start-steps: meta-training starts from a fresh network, whose policy does not "
      "navigate yet, so adaptation has little to change (a pipeline check)",
      flush=True,
    )
    return {}
  print(f"[start] the plain network of {start_path(start)}, each seed from its first seed", flush=True)
  return {"plain": loaded_start(start, spec, network, held_out_targets, seeds)}


def loaded_start(start: str, spec: SceneSpec, network, held_out_targets, seeds: int):
  """The plain network of a trained objnav run (or checkpoint) `start`, its first seed copied to each of `seeds`:
  params (seeds, ...); CheckpointError naming why it does not fit (not one plain network, another network shape,
  other held-out targets)."""
  cfg, trained, _ = load(start_path(start), spec)
  plain = {name: params for name, (agent, params) in trained.items() if agent == "plain"}
  if len(plain) != 1:
    which = f"several plain networks ({', '.join(plain)}): name one checkpoint file" if plain else "no plain network"
    raise checkpoint.CheckpointError(f"--start-from {start}: it holds {which}")
  have, wanted = dataclasses.asdict(cfg.network), dataclasses.asdict(network)
  differ = [f for f in wanted if have[f] != wanted[f]]
  if differ:
    theirs = ", ".join(f"--{f.replace('_', '-')} {have[f]}" for f in differ)
    raise checkpoint.CheckpointError(f"--start-from {start}: its network has {theirs}; run with those flags")
  if tuple(cfg.scenes.held_out_targets) != tuple(held_out_targets):  # else a held-out target was trained on
    raise checkpoint.CheckpointError(
      f"--start-from {start}: it held out {','.join(cfg.scenes.held_out_targets)}, not "
      f"{','.join(held_out_targets)}: pass --held-out-targets {','.join(cfg.scenes.held_out_targets)}"
    )
  return jax.tree_util.tree_map(lambda x: np.repeat(np.asarray(x)[:1], seeds, 0), next(iter(plain.values())))


def run_study(cfg: ObjNavConfig, job: Job):
  """Trains each agent under each algorithm (the same houses and seed keys), saves, evaluates, plots: (summary,
  files)."""
  k_train, k_eval = jax.random.split(jax.random.key(job.run.seed))
  trainer = make_trainer(cfg, job.spec, cfg.algo[0])
  tasks = jax.jit(lambda: training_tasks(trainer, cfg))()  # the pool (with optimal paths) and the priors, shared
  steps = optimal_steps(job.spec, np.asarray(tasks.pool.state.optimal))
  print(
    f"training tasks: {cfg.scenes.pool} houses ({cfg.scenes.train_tasks}); the nearest success viewpoint "
    f"{np.median(steps):.0f} moves away median, {np.percentile(steps, 95):.0f} at the 95th percentile "
    f"(horizon {cfg.scenes.train_horizon})",
    flush=True,
  )
  trained, curves, timing, gate = {}, {}, {}, None
  (job.out / "checkpoints").mkdir(exist_ok=True)
  if devices.is_primary():
    record_arms(cfg, job.out / "config.json")
  for i, (name, algo, agent) in enumerate(runs(cfg)):
    params, curves[name], t = train_one(cfg, job, name, algo, agent, k_train, tasks)
    if devices.is_primary():
      steps = cfg.seeds * cfg.steps_per_seed
      rate = save_trained(job, name, params, cfg, t, steps, "env steps", algo=algo, agent=agent)
      timing[name] = {**t, "env_steps_per_s": round(rate)}
    trained[name] = (agent, params)
    if i == 0 and cfg.pilot_gate:
      gate = pilot_gate(cfg, job, name, agent, params, k_eval)
      if not gate["passed"]:
        break
  if not devices.is_primary():
    return None, []
  np.savez_compressed(job.out / "curves.npz", **{f"{a}.{k}": v for a, c in curves.items() for k, v in c.items()})
  files = []
  graphs = {}
  if any(agent != "plain" for _, _, agent in runs(cfg)):
    mgrl = {n: p["graph"] for n, (agent, p) in trained.items() if agent.startswith("mgrl")}
    grown = {n: np.asarray(g["adj"][0]) for n, g in mgrl.items()}
    plots.graph_plot(job.spec, jax.tree_util.tree_map(np.asarray, tasks.prior), grown, job.out / "graph.png")
    files.append("graph.png")
    prior = np.asarray(tasks.prior.objects)
    pairs = prior.shape[0] * (prior.shape[0] - 1) // 2
    graphs = {
      "prior_edges": int(prior.sum()) // 2,
      "possible_pairs": pairs,
      "room_channel_edges": [int(c.sum()) // 2 for c in np.asarray(tasks.prior.rooms)[:-1]],
      "structure_count": cfg.priors.structure_count,
    }
    for n, g in mgrl.items():  # how full the grown graph is, and how full the paper's rule (one sighting) makes it
      paper_rule = np.maximum(prior, np.asarray(g["counts"][0]) >= 1)
      graphs[f"{n}_edges_seed0"] = int(grown[n].sum()) // 2
      graphs[f"{n}_paper_rule_edges_seed0"] = int(paper_rule.sum()) // 2
      print(
        f"[graph] {n}: {graphs[f'{n}_edges_seed0']} of {pairs} pairs are edges (seed 0; prior "
        f"{graphs['prior_edges']}; the paper's one-sighting rule would give {graphs[f'{n}_paper_rule_edges_seed0']})",
        flush=True,
      )
  failed = gate is not None and not gate["passed"]  # the base learner fails the task: no comparison is run
  summary, more = report(cfg, job.spec, trained, k_eval, job.out) if cfg.eval_episodes and not failed else ({}, [])
  if gate is not None:
    summary["pilot_gate"] = gate
    files.append("pilot/")
  files += more
  if graphs:
    summary["graphs"] = graphs
  curves_plot(curves, cfg.envs * cfg.rollout, job.out / "curves.png", summary.get("random", {}).get("seen_scenes"))
  summary["run"] = {"seeds": cfg.seeds, "env_steps_per_seed": cfg.steps_per_seed, **timing}
  return summary, files + ["curves.png", "curves.npz", "checkpoints/"]


def pilot_gate(cfg: ObjNavConfig, job: Job, name: str, agent: str, params, key) -> dict:
  """Scores the first run on the validation split (never a test split: the gate decides what runs next) by the
  comparison's primary measure (compare.PRIMARY_POLICY) against `cfg.pilot_gate`, passed only where the 95 % lower
  bound clears it; prints and returns {run, split, policy, success, success_ci, gate, lower_bound, passed}. Every
  process scores it (all must agree to go on); process 0 writes pilot/table.md."""
  only = dataclasses.replace(cfg, scenes=dataclasses.replace(cfg.scenes, splits=(VALIDATION,)))
  only = dataclasses.replace(only, c_twin_episodes=0, trajectories=0, video=0)
  with tempfile.TemporaryDirectory() as scratch:
    out = job.out / "pilot" if devices.is_primary() else Path(scratch)
    out.mkdir(exist_ok=True)
    summary, _ = report(only, job.spec, {name: (agent, params)}, key, out, layouts={})
  policy = compare.PRIMARY_POLICY  # the comparison's primary measure
  score = summary[name + ("_sampled" if policy == "sampled" else "")][VALIDATION]
  mean, half = score["success"], score["success_ci"]
  gate = {"run": name, "split": VALIDATION, "policy": policy, "success": mean, "success_ci": half}
  gate.update(gate=cfg.pilot_gate, lower_bound=None if half is None else mean - half)
  gate["passed"] = not devices.any_process(not stats.gate(mean, half, cfg.pilot_gate))  # every process the same
  bound = "no interval" if half is None else f"± {100 * half:.1f} %, 95 % lower bound {100 * (mean - half):.1f} %"
  print(
    f"[pilot gate] {name}: validation success ({policy}) {100 * mean:.1f} % ({bound}) against the gate of "
    f"{100 * cfg.pilot_gate:.0f} %: "
    + ("passed, the other runs train" if gate["passed"] else "FAILED, no comparison is run (fix the base learner)"),
    flush=True,
  )
  return gate


def report(cfg: ObjNavConfig, spec: SceneSpec, trained: dict, key, out: Path, player=None, layouts=compare.LAYOUTS):
  """Scores {name: (agent, params (S, ...))} and the random policy on the same episodes of every split; tests the
  papers' orderings; writes table.md (the papers' `layouts`), trajectories.png and video.gif (show_best); returns
  (summary, files).
  summary[name][split][field]; also per room type, the C twin and the claims. `player(env, name, agent)` makes a
  run's evaluate.make_play-shaped player (default: the agent playing without adapting)."""
  env = make_env(cfg.scenes, spec, cfg.scenes.eval_horizon)
  nets = {agent: make_net(cfg.network, cfg.priors, spec, env.num_actions, agent) for agent, _ in trained.values()}
  player = player or (lambda env, name, agent: ev.make_play(env, nets[agent]))
  plays = {name: player(env, name, agent) for name, (agent, _) in trained.items()}
  twin_episodes = cfg.c_twin_episodes
  unseen = held_out(spec, cfg.scenes.held_out_targets)
  seeds, n = cfg.seeds, cfg.eval_episodes
  first_name, (_, first) = next(iter(trained.items()))  # the random policy runs its program; its parameters go unread
  summary, rooms, c_twin, paired = {}, {}, {}, {}
  t0 = time.perf_counter()
  sc = cfg.scenes

  def draw(first, allowed, tries):  # min_moves 0: the papers' episodes, any spawn
    if not sc.min_moves:
      return seeded_tasks(env, first, n, allowed), jnp.ones(n, bool)
    return navigable_tasks(env, first, n, allowed, sc.min_moves, tries)

  draw = jax.jit(draw, static_argnums=2)  # one program for the unseen splits, one for the training houses
  distances = {}
  shown = "unseen_scenes" if "unseen_scenes" in sc.splits else sc.splits[0]  # the split the figures draw
  for split in sc.splits:
    i = EVAL_SPLITS.index(split)  # each split's policy keys, whichever are scored
    # seen_scenes searches the training pool only: seeds 0 .. pool − 1
    tries = max(1, min(sc.search_tries, sc.pool // n)) if split == "seen_scenes" else sc.search_tries
    tasks, found = draw(*split_seeds(split, unseen, sc.unseen_seed, sc.validation_seed), tries)
    facts = ev.episode_facts(env, tasks)
    distances[split] = ev.distance_summary(facts, np.asarray(found))
    print(f"[eval] {split}: {ev.distance_line(distances[split])}", flush=True)
    keys = jax.random.split(jax.random.fold_in(key, i), seeds)
    outcomes = {"random": plays[first_name](first, tasks, keys, ev.MODES.index("random"))}
    for name, (agent, params) in trained.items():
      outcomes[name] = plays[name](params, tasks, keys, ev.MODES.index("greedy"))
      outcomes[f"{name}_sampled"] = plays[name](params, tasks, keys, ev.MODES.index("sampled"))
    for agent, episodes in outcomes.items():
      summary.setdefault(agent, {})[split] = ev.score(episodes, facts)
      rooms.setdefault(agent, {})[split] = ev.by_room(episodes, facts, spec.room_names)
    paired[split] = {
      a: {"success": np.asarray(e.success), "spl": ev.spl(e, facts["optimal_metres"]), "steps": np.asarray(e.steps)}
      for a, e in outcomes.items()
    }
    print(f"[eval] {split}: " + ", ".join(f"{a} {summary[a][split]['success']:.3f}" for a in outcomes), flush=True)
    if split == shown:
      drawn = (tasks, facts, outcomes)
    if split == "unseen_scenes" and twin_episodes:
      few = jax.tree_util.tree_map(lambda x: x[:twin_episodes], tasks)
      for algo, (agent, params) in trained.items():
        c = ev.c_twin(env, nets[agent], params, few)
        mjx_ok = np.asarray(outcomes[algo].success)[:, :twin_episodes]
        c_twin[algo] = {"episodes": int(mjx_ok.size), "same_outcome": float((mjx_ok == c.success).mean())}
        c_twin[algo]["mjx_success"], c_twin[algo]["mjx_success_ci"] = mean_ci(mjx_ok)
        c_twin[algo]["c_success"], c_twin[algo]["c_success_ci"] = mean_ci(c.success)
        print(
          f"[c twin] {algo}: MJX {c_twin[algo]['mjx_success']:.3f}, C {c_twin[algo]['c_success']:.3f}, same "
          f"outcome in {100 * c_twin[algo]['same_outcome']:.1f} % of {c_twin[algo]['episodes']}",
          flush=True,
        )
  algos = cfg.algo
  addressable = cfg.network.target in ("word", "cosine")  # a held-out target's input was trained: a claim there
  verdicts = [row for algo in algos for row in compare.claims(paired, algo, addressable)]
  text = (
    plots.table(summary, seeds, n, c_twin, rooms)
    + "\n"
    + "".join(compare.paper_tables(summary, layouts, algo) for algo in algos)
    + (compare.claims_table(verdicts) if verdicts else "")
  )
  (out / "table.md").write_text(text)
  print(text)
  shows = bool(trained) and bool(cfg.trajectories or cfg.video)
  files = ["table.md"] + (show_best(cfg, env.spec, summary, trained, *drawn, shown, out) if shows else [])
  summary = {
    **summary,
    "by_target_room": rooms,
    "episode_distances": distances,
    "c_twin": c_twin,
    "claims": verdicts,
    "eval_s": round(time.perf_counter() - t0, 1),
  }
  return summary, files


def show_best(
  cfg: ObjNavConfig, spec: SceneSpec, summary: dict, trained: dict, tasks, facts, outcomes, split: str, out: Path
):
  """trajectories.png and video.gif of the best run (greedy success on validation where it was scored, else on
  `split`) at its best seed there, playing `split`'s episodes: successes first, failures after; the files."""
  by = VALIDATION if VALIDATION in summary[next(iter(trained))] else split
  name = max(trained, key=lambda n: summary[n][by]["success"])
  seed = int(np.argmax(summary[name][by]["per_seed"]["success"]))
  episodes = jax.tree_util.tree_map(lambda x: np.asarray(x[seed]), outcomes[name])
  wins, losses = list(np.flatnonzero(episodes.success)), list(np.flatnonzero(~episodes.success))

  def picks(k):  # half successes, half failures; too few of one kind, the rest fill in
    half = (k + 1) // 2
    return (wins[:half] + losses[: k // 2] + wins[half:] + losses[k // 2 :])[:k]

  title = f"{name}, greedy, {split}, seed {seed} (the best on {by})"
  files = []
  if cfg.trajectories:
    plots.trajectories_plot(spec, tasks, episodes, facts, picks(cfg.trajectories), out / "trajectories.png", title)
    files.append("trajectories.png")
  if cfg.video:
    plots.episode_video(spec, tasks, episodes, picks(cfg.video), out / "video.gif", f"{name} (seed {seed})")
    files.append("video.gif")
  print(f"[figures] {', '.join(files)}: {title}", flush=True)
  return files


def load(path: Path, spec: SceneSpec):
  """(ObjNavConfig, {name: (agent, params)}, seed) from a run directory or one checkpoint file; CheckpointError if
  foreign. A run saved before evaluation tasks needed a search is scored, as it was, on the papers' episodes."""
  cfg, files = read_run(path, ObjNavConfig, "objnav")
  if "min_moves" not in files[0][1]["config"].get("scenes", {}):  # a run from before episodes that need a search
    cfg = dataclasses.replace(cfg, scenes=dataclasses.replace(cfg.scenes, min_moves=0, splits=SPLITS))
  trained, seed = {}, None
  for f, meta in files:  # sorted by name; put back in training order below
    seed = meta.get("seed")
    agent = canonical_agent(meta.get("agent", "plain"))
    if agent not in AGENTS:
      raise checkpoint.CheckpointError(f"{f}: agent {agent!r} is unknown to this version of jaxnav")
    net = make_net(cfg.network, cfg.priors, spec, len(ACTIONS), agent)
    like = jax.eval_shape(lambda k: jax.vmap(net.init)(jax.random.split(k, cfg.seeds)), jax.random.key(0))
    trained[meta.get("policy", f.stem)] = (agent, checkpoint.load(f, like)[0])
  order = [name for name, _, _ in runs(cfg)]
  trained = dict(sorted(trained.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)))
  return cfg, trained, seed


def evaluate(loaded, spec: SceneSpec, episodes, seed, out: Path):
  """jaxnav.eval's step: re-scores loaded checkpoints -> (summary, output files)."""
  return rescore(loaded, episodes, seed, out, lambda cfg, trained, key: report(cfg, spec, trained, key, out), "seeds")


class ObjNavStudy(Study):
  """--task objnav: actor-critic agents under A2C and PPO, their env batch sharded over devices and processes."""

  config, agents, resumable, scored = ObjNavConfig, tuple(AGENTS), True, True
  evaluation = ("eval_episodes", "c_twin_episodes", "trajectories", "video")
  # one: a single device's program already spreads each seed's env batch over every core, and more host devices
  # only split each PPO minibatch and all-reduce its gradient (1.3x faster for one seed; eval/bench/README.md)
  cpu_devices = 1

  validate, train, checkpoints = staticmethod(validate), staticmethod(run_study), staticmethod(checkpoints)
  load, score = staticmethod(load), staticmethod(evaluate)

  def shards(self, cfg: ObjNavConfig) -> tuple[int, str]:
    if "ppo" in cfg.algo:
      return cfg.envs // cfg.learning.minibatches, "envs per PPO minibatch"
    return cfg.envs, "envs per seed"


STUDY = ObjNavStudy()
