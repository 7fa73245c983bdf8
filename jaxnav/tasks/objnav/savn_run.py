"""`python -m jaxnav.train --task objnav --meta savn`: distil-adapt's Table 1 in the MJX houses — episodic A2C
agents with and without SAVN's test-time adaptation (`--agent gcn_input,savn,gtn_critic,gtn_critic_savn`),
meta-trained as resumable runs, then scored on the three splits adapting as they go, beside the random policy,
with the papers' orderings tested; and loading them for jaxnav.eval."""

import dataclasses
from functools import partial
from pathlib import Path

import jax
import numpy as np

from jaxnav import checkpoint
from jaxnav.algos.on_policy import CURVES
from jaxnav.envs.objnav import ACTIONS
from jaxnav.nn.learned_loss import learned_loss
from jaxnav.plots import curves_plot
from jaxnav.spec import SceneSpec
from jaxnav.tasks.objnav import compare, savn
from jaxnav.tasks.objnav.checks import validate_savn
from jaxnav.tasks.objnav.config import SavnConfig, savn_methods, savn_scoring, start_config
from jaxnav.tasks.objnav.run import check_start, given_starts, report, train_starts
from jaxnav.tasks.objnav.trainer import episodic_tasks, make_env, make_net
from jaxnav.workflow import Job, Study, read_run, rescore, resumable, save_trained

SAVN_CURVES = CURVES + ("inner_steps",)  # the mean inner steps an episode took


def start_names(cfg: SavnConfig) -> dict:
  """{agent: the resumable name of its PPO start} for the agents the runs use (none without --start-steps)."""
  if not cfg.start.start_steps:
    return {}
  agents = list(dict.fromkeys(agent for _, agent, _ in savn_methods(cfg.agent)))
  agents.sort(key=lambda a: a != "plain")  # plain first (the pilot gate scores it), the rest in the runs' order
  return {agent: f"start_{agent}" for agent in agents}


def checkpoints(cfg: SavnConfig) -> list:
  return [(name, start_config(cfg, cfg.seeds)) for name in start_names(cfg).values()] + [
    (name, cfg) for name in cfg.agent
  ]


def with_frozen(trained: dict) -> dict:
  """The runs, each adapting one followed by itself with its inner steps off (`<name>_frozen`: the same θ₀ and φ),
  so that the adaptation's own effect is paired within one meta-trained network."""
  out = {}
  for name, agent, adapts in savn_methods(trained):
    out[name] = trained[name]
    if adapts:
      out[name + compare.FROZEN] = trained[name]
  return out


def player(cfg: SavnConfig):
  """report's player: each run plays its episodes with its own adaptation (none for the plain agents and for an
  adapting run played frozen)."""

  def make(env, name, agent):
    net = make_net(cfg.network, cfg.priors, env.spec, env.num_actions, agent)
    adapts = not name.endswith(compare.FROZEN) and savn_methods([name])[0][2]
    return savn.make_play(env, net, savn.adaptation(cfg, adapts))

  return make


def scores(cfg: SavnConfig, spec: SceneSpec, trained: dict, key, out: Path):
  """report's (summary, files) for the runs, each adapting as it was trained to and each adapting one also
  frozen, and the adapting runs' table; the random policy plays through the first run's player, so its unused
  adaptation figures are dropped."""
  summary, files = report(savn_scoring(cfg), spec, with_frozen(trained), key, out, player(cfg), compare.SAVN_LAYOUTS)
  for score in summary.get("random", {}).values():
    for field in ("inner_steps", "inner_steps_ci", "changed", "changed_ci"):
      score.pop(field, None)
  adapting = [name for name, _, adapts in savn_methods(trained) if adapts]
  if adapting:
    adapting_table(summary, adapting, out / "table.md")
  return summary, files


def run_savn(cfg: SavnConfig, job: Job):
  """Trains each agent's PPO start (with --start-steps), meta-trains every run from it (the same houses and seed
  keys), saves, evaluates with adaptation, plots."""
  k_train, k_eval = jax.random.split(jax.random.key(job.run.seed))
  env = make_env(cfg.scenes, job.spec, cfg.scenes.train_horizon)
  tasks = jax.jit(lambda: episodic_tasks(env, cfg))()
  trained, curves, timing = {}, {}, {}
  (job.out / "checkpoints").mkdir(exist_ok=True)
  starts, gate, start_timing, start_files = train_starts(
    start_config(cfg, cfg.seeds), job, start_names(cfg), jax.random.fold_in(k_train, 1), k_eval
  )
  if gate is not None and not gate["passed"]:  # the start does not navigate: nothing is meta-trained on it
    return {"pilot_gate": gate, "run": {"seeds": cfg.seeds, **start_timing}}, start_files
  if not cfg.start.start_steps:
    starts = given_starts(cfg.start.start_from, job.spec, cfg.network, cfg.scenes.held_out_targets, cfg.seeds)
  for name, agent, adapts in savn_methods(cfg.agent):
    net = make_net(cfg.network, cfg.priors, job.spec, env.num_actions, agent)
    a = savn.adaptation(cfg, adapts)
    init = partial(savn.meta_init, cfg, net, a, start=starts.get(agent))
    run = partial(savn.meta_run, cfg, env, net, a)
    what = (
      f"{cfg.seeds} seed(s) x {cfg.updates} meta-updates of {cfg.envs} episodes of {cfg.scenes.train_horizon} "
      f"steps"
      + (f", each adapting {cfg.adaptations}x every {cfg.adapt_every} steps" if adapts else ", no adaptation")
      + (f", from the {agent} network's start" if agent in starts else "")
    )
    state, curves[name], t = resumable(
      job, name, cfg, init, run, k_train, SAVN_CURVES, cfg.seeds, cfg.updates, None, what, args=(tasks,)
    )
    params = jax.tree_util.tree_map(np.asarray, state.params)
    episodes = cfg.seeds * cfg.updates * cfg.envs
    rate = save_trained(
      job, name, params, cfg, t, episodes, "episodes", digits=1, meta="savn", agent=agent, adapts=adapts
    )
    trained[name] = (agent, params)
    timing[name] = {
      **{k: round(v, 2) for k, v in t.items()},
      "episodes_per_s": round(rate, 1),
    }
  np.savez_compressed(job.out / "curves.npz", **{f"{a}.{k}": v for a, c in curves.items() for k, v in c.items()})
  summary, files = scores(cfg, job.spec, trained, k_eval, job.out) if cfg.eval_episodes else ({}, [])
  curves_plot(
    curves,
    cfg.envs,
    job.out / "curves.png",
    summary.get("random", {}).get("seen_scenes"),
    xlabel="meta-training episodes per seed",
  )
  if gate is not None:
    summary["pilot_gate"] = gate
  summary["run"] = {"seeds": cfg.seeds, "episodes_per_seed": cfg.updates * cfg.envs, **start_timing, **timing}
  return summary, files + start_files + ["curves.png", "curves.npz", "checkpoints/"]


def adapting_table(summary: dict, runs: list, path: Path) -> None:
  """Appends to table.md (and prints) each adapting run's inner steps per episode and the share of episodes whose
  greedy actions adaptation changed, per split, greedy and sampled."""
  lines = [
    "## Adaptation while navigating: inner steps per episode / episodes whose greedy actions it changed (%)",
    "",
    "| run | split | inner steps (greedy) | changed (greedy) | inner steps (sampled) | changed (sampled) |",
    "|---|---|---|---|---|---|",
  ]
  for name in runs:
    for split, greedy in summary[name].items():
      cells = [
        f"{x['inner_steps']:.2f} | {100 * x['changed']:.1f} ± {100 * (x['changed_ci'] or 0):.1f}"
        for x in (greedy, summary[f"{name}_sampled"][split])
      ]
      lines.append(f"| {name} | {split} | " + " | ".join(cells) + " |")
  text = "\n".join(lines) + "\n"
  with path.open("a") as f:
    f.write("\n" + text)
  print(text, flush=True)


def load(path: Path, spec: SceneSpec):
  """(SavnConfig, {name: (agent, params)}, seed) from a run directory or one checkpoint; CheckpointError if foreign.
  The config's --start-from is dropped: scoring a trained run needs no start."""
  c, files = read_run(path, SavnConfig, "objnav", "savn")
  # trained: where its training started is spent (and not re-checked)
  c = dataclasses.replace(c, start=dataclasses.replace(c.start, start_from=""))
  trained, seed, cfg = {}, None, c
  for f, meta in files:
    try:
      agent = savn_methods([meta["policy"]])[0][1]
    except (KeyError, ValueError) as e:
      raise checkpoint.CheckpointError(f"{f}: it does not fit this version of jaxnav ({e})") from None
    seed = meta.get("seed")
    net, loss = make_net(c.network, c.priors, spec, len(ACTIONS), agent), learned_loss(c.adapt_every)
    like = jax.eval_shape(
      lambda k: jax.vmap(lambda kk: {"net": net.init(kk), "loss": loss.init(kk)})(jax.random.split(k, c.seeds)),
      jax.random.key(0),
    )
    trained[meta["policy"]] = (agent, checkpoint.load(f, like)[0])
  order = list(cfg.agent)
  return cfg, dict(sorted(trained.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order))), seed


def evaluate(loaded, spec: SceneSpec, episodes, seed, out: Path):
  """jaxnav.eval's step: re-scores loaded checkpoints, adapting as they were trained to -> (summary, files)."""

  return rescore(loaded, episodes, seed, out, lambda cfg, trained, key: scores(cfg, spec, trained, key, out), "seeds")


class SavnStudy(Study):
  """--task objnav --meta savn: SAVN and distil-adapt's Table 1."""

  config, agents, resumable, scored = SavnConfig, SavnConfig().agent, True, True

  def validate(self, cfg: SavnConfig, spec: SceneSpec) -> None:
    """The config's checks, then the start it will load."""
    validate_savn(cfg, spec)
    check_start(cfg, spec)

  train, checkpoints = staticmethod(run_savn), staticmethod(checkpoints)
  load, score = staticmethod(load), staticmethod(evaluate)


SAVN = SavnStudy()
