"""`python -m jaxnav.train --task keys [--meta maml]`: the keys study and text-MAML on it, as resumable runs that
write their tables, plots, curves and checkpoints to the run directory."""

import dataclasses
import time
from functools import partial

import jax
import numpy as np

from jaxnav import checkpoint, devices, plots
from jaxnav.algos import text_maml
from jaxnav.algos.text_maml import METHODS
from jaxnav.tasks.keys import evaluate as kev
from jaxnav.tasks.keys import maml as km
from jaxnav.tasks.keys import report
from jaxnav.tasks.keys import trainer as ktrain
from jaxnav.tasks.keys.checks import validate_keys, validate_maml
from jaxnav.tasks.keys.config import KeysConfig, MamlConfig
from jaxnav.tasks.keys.plots import keys_curves, pretraining_curves
from jaxnav.workflow import Job, Study, resumable, save_trained


def variants(cfg: KeysConfig) -> list:
  """[(name, pretrained)]: plain REINFORCE, then (with pretrain_steps) the proxy-task pre-trained agents."""
  return [("gcn", False)] + ([("gcn_pretrained", True)] if cfg.pretrain_steps else [])


def study_checkpoints(cfg: KeysConfig) -> list:
  return [(name, cfg) for name, _ in variants(cfg)]


def train_variant(cfg: KeysConfig, job: Job, name: str, pretrained: bool, key):
  """Trains one variant of the keys study, resumably: (params, houses, curves, timing)."""
  trainer = ktrain.make_trainer(cfg, job.spec, pretrained)
  shards = job.run.devices > 1
  sharding = devices.agent_sharding(job.run.devices, jax.eval_shape(trainer.init, key)) if shards else None
  what = (
    f"{cfg.agents} agents x {cfg.train_episodes} episodes ({cfg.updates} updates of "
    f"{cfg.episodes_per_update}{f', after {cfg.pretrain_steps} proxy-task steps' if pretrained else ''})"
  )
  state, curves, timing = resumable(
    job,
    name,
    cfg,
    trainer.init,
    trainer.run,
    key,
    ("success", "steps", "reward", "loss"),
    cfg.agents,
    cfg.updates,
    sharding,
    what,
  )  # the same key for every variant: same inits and houses
  params, houses = (
    devices.to_host((state.params, state.houses)) if jax.process_count() > 1 else (state.params, state.houses)
  )
  return params, houses, curves, {k: round(v, 2) for k, v in timing.items()}


def run_study(cfg: KeysConfig, job: Job):
  """Trains every agent (without, then with pre-training) in jitted chunks, saves, evaluates, plots. A worker
  process of a multi-host job trains its shard beside process 0 and writes nothing: (None, [])."""
  k_train, k_eval = jax.random.split(jax.random.key(job.run.seed))
  if not devices.is_primary():
    for name, pretrained in variants(cfg):
      train_variant(cfg, job, name, pretrained, k_train)
    return None, []
  out = job.out
  trained, curves, timing = {}, {}, {}
  (out / "checkpoints").mkdir(exist_ok=True)
  for name, pretrained in variants(cfg):
    params, houses, curves[name], t = train_variant(cfg, job, name, pretrained, k_train)
    episodes = cfg.agents * cfg.train_episodes
    rate = save_trained(job, name, {"params": params, "houses": houses}, cfg, t, episodes, "episodes")
    trained[name] = params, houses
    timing[name] = {
      **t,
      "episodes_per_s": round(rate),
      "episodes_to_0.8": kev.episodes_to_reach(curves[name], cfg, 0.8),
      "episodes_to_0.9": kev.episodes_to_reach(curves[name], cfg, 0.9),
    }
  if cfg.eval_episodes:
    print("evaluating ...", flush=True)
  summary = report.report(cfg, job.spec, trained, k_eval, out) if cfg.eval_episodes else {}  # 0: jaxnav.eval later
  summary["run"] = {"agents": cfg.agents, "episodes_per_agent": cfg.train_episodes, **timing}
  np.savez_compressed(out / "curves.npz", **{f"{name}.{k}": v for name, c in curves.items() for k, v in c.items()})
  keys_curves(curves["gcn"], cfg, out / "curves.png")
  if len(curves) > 1:
    pretraining_curves(curves, cfg, out / "pretraining.png")
  for name, t in timing.items():
    print(f"[{name}] episodes to 0.8 success: {t['episodes_to_0.8']}, to 0.9: {t['episodes_to_0.9']}")
  files = (
    (["table.md", "classwise.png"] if cfg.eval_episodes else [])
    + ["curves.png"]
    + (["pretraining.png"] if len(curves) > 1 else [])
    + ["curves.npz", "checkpoints/"]
  )
  return summary, files


def encodings(cfg: MamlConfig) -> list:
  """The study's target encoding, then (with onehot_ablation) the other one."""
  return [cfg.target_encoding] + (
    ["onehot" if cfg.target_encoding == "word" else "word"] if cfg.onehot_ablation else []
  )


def maml_checkpoints(cfg: MamlConfig) -> list:
  return [(f"maml_{e}", cfg) for e in encodings(cfg)]


def run_maml(cfg: MamlConfig, job: Job):
  """text-MAML on the keys task for `seeds` seeds vmapped, in resumable chunks of meta-updates, then evaluated
  (and once more with the other target encoding for the ablation: the same compiled programs, the encoding is an
  array); writes the table, adaptation and meta-training plots, curves and meta-parameters."""
  out, spec = job.out, job.spec
  axes = km.StudyState(0, 0, 0, 0, 0, 0, None)  # the update counter is shared by the seeds
  begin = jax.vmap(partial(km.begin, cfg, spec), (0, None), axes)
  advance = lambda st, n: jax.vmap(lambda s: km.advance(cfg, spec, s, n), (axes,), (axes, 0))(st)  # noqa: E731
  finish = jax.jit(jax.vmap(partial(km.finish, cfg, spec), (axes,)))
  seed_keys = jax.random.split(jax.random.key(job.run.seed), cfg.maml.seeds)
  results, timing, programs = {}, {}, {}  # one set of compiled programs for both encodings (an array in the state)
  for encoding in encodings(cfg):
    vectors = km.target_vectors(spec, dataclasses.replace(cfg, target_encoding=encoding))
    what = (
      f"{cfg.maml.seeds} seeds x {cfg.maml.iterations} meta-updates of {cfg.maml.meta_batch} tasks, the plain agent on "
      f"the same {cfg.maml.iterations * cfg.maml.episodes_per_update} episodes; {encoding} targets"
    )
    state, curves, t = resumable(
      job,
      f"maml_{encoding}",
      cfg,
      lambda kv: begin(*kv),
      advance,
      (seed_keys, vectors),
      text_maml.CURVES,
      cfg.maml.seeds,
      cfg.maml.iterations,
      what=what,
      programs=programs,
    )
    print(
      f"[maml_{encoding}] evaluating {len(km.SCENARIOS)} scenarios x {cfg.maml.eval_tasks} tasks x "
      f"{len(METHODS)} methods ...",
      flush=True,
    )
    t0 = time.perf_counter()
    if "finish" not in programs:
      programs["finish"] = finish.lower(state).compile()
    t1 = time.perf_counter()
    result = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(programs["finish"](state)))
    t["compile_s"] += t1 - t0
    t["wall_s"] = t.pop("train_wall_s") + time.perf_counter() - t1
    results[encoding] = {**result, "curves": curves}
    timing[f"{encoding}_targets"] = {k: round(v, 2) for k, v in t.items()}
    print(f"[maml_{encoding}] done: {t['wall_s']:.1f} s after {t['compile_s']:.1f} s compiling", flush=True)
  main = results[cfg.target_encoding]
  summary = km.summarise(main)
  episodes = cfg.maml.iterations * cfg.maml.episodes_per_update
  summary["run"] = {"seeds": cfg.maml.seeds, "meta_training_episodes": episodes, **timing}
  text = km.table(summary, cfg)
  if cfg.onehot_ablation:
    summary["ablation_target_encoding"] = {enc: km.summarise(r) for enc, r in results.items()}
    text += "\n" + km.ablation_table(summary["ablation_target_encoding"])
  (out / "table.md").write_text(text)
  print(text)
  title = "keys task: adaptation to unfamiliar tasks"
  plots.maml_adaptation(main, km.SCENARIOS, out / "adaptation.png", title, every=cfg.maml.score_every)
  plots.maml_training(main["curves"], out / "meta_training.png", "plain REINFORCE agent (no_adapt's)")
  np.savez_compressed(
    out / "curves.npz",
    **{
      f"{enc}.{scenario}.{method}.{field}": r[scenario][method][field]
      for enc, r in results.items()
      for scenario in km.SCENARIOS
      for method in METHODS
      for field in km.FIELDS
    },
    **{f"{enc}.{k}": v for enc, r in results.items() for k, v in r["curves"].items()},
  )
  (out / "checkpoints").mkdir(exist_ok=True)
  checkpoint.save(
    out / "checkpoints" / "maml.npz",
    main["params"],
    {"task": "keys", "meta": "maml", "seed": job.run.seed, "seeds": cfg.maml.seeds, "config": dataclasses.asdict(cfg)},
  )
  return summary, ["table.md", "adaptation.png", "meta_training.png", "curves.npz", "checkpoints/maml.npz"]


class KeysStudy(Study):
  """--task keys: the keys paper's study, its agents sharded over devices and processes."""

  config, agents, resumable, scored = KeysConfig, ("gcn",), True, True

  validate, train, checkpoints = staticmethod(validate_keys), staticmethod(run_study), staticmethod(study_checkpoints)
  load, score = staticmethod(report.load), staticmethod(report.evaluate)

  def shards(self, cfg: KeysConfig) -> tuple[int, str]:
    return cfg.agents, "agents"


class KeysMaml(Study):
  """--task keys --meta maml: text-MAML on the map graph."""

  config, agents, resumable = MamlConfig, ("gcn",), True

  validate, train, checkpoints = staticmethod(validate_maml), staticmethod(run_maml), staticmethod(maml_checkpoints)


STUDY, MAML = KeysStudy(), KeysMaml()
