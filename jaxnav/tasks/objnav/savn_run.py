"""`python -m jaxnav.train --task objnav --meta savn`: distil-adapt's Table 1 in the MJX houses — episodic A2C
agents with and without SAVN's test-time adaptation (`--agent gcn_input,savn,gtn_critic,gtn_critic_savn`),
meta-trained as resumable runs, then scored on the three splits adapting as they go, beside the random policy,
with the papers' orderings tested; and loading them for jaxnav.eval."""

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
from jaxnav.tasks.objnav.config import SavnConfig, savn_methods, validate_savn
from jaxnav.tasks.objnav.run import report
from jaxnav.tasks.objnav.trainer import episodic_tasks, make_env, make_net
from jaxnav.workflow import Job, Task, read_run, rescore, resumable, save_trained

SAVN_CURVES = CURVES + ("inner_steps",)  # the mean inner steps an episode took


def adaptation(cfg: SavnConfig, adapts: bool) -> savn.Adaptation:
  return savn.Adaptation(cfg.adapt_every, cfg.adaptations if adapts else 0, cfg.inner_lr, cfg.first_order)


def checkpoints(cfg: SavnConfig) -> list:
  return [(name, cfg) for name in cfg.agent]


def player(cfg: SavnConfig):
  """report's player: each run plays its episodes with its own adaptation (none for the plain agents)."""
  adapts = {name: a for name, _, a in savn_methods(cfg.agent)}

  def make(env, name, agent):
    net = make_net(cfg, env.spec, env.num_actions, agent)
    return savn.make_play(env, net, adaptation(cfg, adapts[name]))

  return make


def run_savn(cfg: SavnConfig, job: Job):
  """Meta-trains every run (the same houses and seed keys), saves, evaluates with adaptation, plots."""
  k_train, k_eval = jax.random.split(jax.random.key(job.run.seed))
  env = make_env(cfg, job.spec, cfg.scenes.train_horizon)
  tasks = jax.jit(lambda: episodic_tasks(env, cfg))()
  trained, curves, timing = {}, {}, {}
  (job.out / "checkpoints").mkdir(exist_ok=True)
  for name, agent, adapts in savn_methods(cfg.agent):
    net = make_net(cfg, job.spec, env.num_actions, agent)
    a = adaptation(cfg, adapts)
    init, run = partial(savn.meta_init, cfg, net, a), partial(savn.meta_run, cfg, env, net, a)
    what = (
      f"{cfg.seeds} seed(s) x {cfg.updates} meta-updates of {cfg.envs} episodes of {cfg.scenes.train_horizon} "
      f"steps" + (f", each adapting {cfg.adaptations}x every {cfg.adapt_every} steps" if adapts else ", no adaptation")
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
  summary, files = (
    report(cfg, job.spec, trained, k_eval, job.out, player(cfg), compare.SAVN_LAYOUTS)
    if cfg.eval_episodes
    else ({}, [])
  )
  curves_plot(
    curves,
    cfg.envs,
    job.out / "curves.png",
    summary.get("random", {}).get("seen_scenes"),
    xlabel="meta-training episodes per seed",
  )
  summary["run"] = {"seeds": cfg.seeds, "episodes_per_seed": cfg.updates * cfg.envs, **timing}
  return summary, files + ["curves.png", "curves.npz", "checkpoints/"]


def load(path: Path, spec: SceneSpec):
  """(SavnConfig, {name: (agent, params)}, seed) from a run directory or one checkpoint; CheckpointError if foreign."""
  c, files = read_run(path, SavnConfig, "objnav", "savn")
  trained, seed, cfg = {}, None, c
  for f, meta in files:
    try:
      agent = savn_methods([meta["policy"]])[0][1]
    except (KeyError, ValueError) as e:
      raise checkpoint.CheckpointError(f"{f}: it does not fit this version of jaxnav ({e})") from None
    seed = meta.get("seed")
    net, loss = make_net(c, spec, len(ACTIONS), agent), learned_loss(c.adapt_every)
    like = jax.eval_shape(
      lambda k: jax.vmap(lambda kk: {"net": net.init(kk), "loss": loss.init(kk)})(jax.random.split(k, c.seeds)),
      jax.random.key(0),
    )
    trained[meta["policy"]] = (agent, checkpoint.load(f, like)[0])
  order = list(cfg.agent)
  return cfg, dict(sorted(trained.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order))), seed


def evaluate(loaded, spec: SceneSpec, episodes, seed, out: Path):
  """jaxnav.eval's step: re-scores loaded checkpoints, adapting as they were trained to -> (summary, files)."""

  def score(cfg, trained, key):
    return report(cfg, spec, trained, key, out, player(cfg), compare.SAVN_LAYOUTS)

  return rescore(loaded, episodes, seed, out, score, "seeds")


SAVN = Task(
  SavnConfig,
  validate_savn,
  run_savn,
  agents=SavnConfig().agent,
  resumable=True,
  checkpoints=checkpoints,
  load=load,
  evaluate=evaluate,
)
