"""The objnav study's config: actor-critic agents (A2C, PPO) trained in the batched MJX houses, and their evaluation."""

import dataclasses
from functools import partial

import jax
import numpy as np

from jaxnav.algos import text_maml
from jaxnav.algos.on_policy import ALGOS, Budget, Learning, learning_error, minibatch_error
from jaxnav.algos.text_maml import Settings
from jaxnav.config import option
from jaxnav.envs.objnav import ObjectNav
from jaxnav.nn.actor_critic import AGENTS, Network, canonical_agent
from jaxnav.priors import Priors
from jaxnav.spec import SceneSpec, SpecError
from jaxnav.splits import EVAL_SPLITS, HELD_OUT_TARGETS, VALIDATION, held_out, navigable_tasks, task_distance

TRAIN_TASKS = ("full", "search")
PACKAGED_START = "objnav_ppo"  # jaxnav/weights/objnav_ppo: plain PPO with the cosine target, 4M env steps


@dataclasses.dataclass(frozen=True)
class Scenes:
  # a pool of 1,024 tasks is learnt by heart, more generalise (eval/objnav/README.md, the default run)
  pool: int = option(8192, "training tasks (layout seeds 0 .. pool−1, trained targets)", min=1)
  held_out_targets: tuple = option(HELD_OUT_TARGETS, "comma-separated target classes kept for the unseen_targets split")
  unseen_seed: int = option(1_000_000, "first layout seed of the unseen test splits (must exceed pool)", min=1)
  validation_seed: int = option(
    500_000, "first layout seed of the validation split (houses of neither the pool nor the test splits)", min=1
  )
  splits: tuple = option(
    EVAL_SPLITS, f"splits to score, comma-separated: {', '.join(EVAL_SPLITS)} (tune on validation only)"
  )
  ruleset: str = option("keys", "placement rule set of the spec")
  min_moves: int = option(
    5,
    "evaluation tasks need a search: at least this many moves to the nearest success viewpoint, the target out "
    "of view at the spawn (0: the papers' unfiltered episodes)",
    min=0,
  )
  search_tries: int = option(
    8, "layout seeds per evaluation task in search of such tasks (seen_scenes: within the pool)", min=1
  )
  train_tasks: str = option(
    "full", "training tasks: full (any spawn, as the papers) or search (drawn as the evaluation tasks)"
  )
  # The default training tasks' nearest success viewpoints: median 26 moves, 95th percentile 61 (printed by each
  # run): 100 steps lets training reach nearly every target; evaluation allows 200 (SAVN: 30 training, 100).
  train_horizon: int = option(100, "episode limit in training (env steps)", min=1)
  eval_horizon: int = option(200, "episode limit in evaluation (env steps)", min=1)


@dataclasses.dataclass(frozen=True)
class ObjNavConfig(Budget):
  """The objnav study: `seeds` agents per algorithm trained in one program, evaluated on the three test splits and
  the validation split."""

  # The defaults are the main job: the graph comparison's best agent (MGRL, eval/objnav/graph_agents/) with its
  # learner, chosen on validation (eval/objnav/learner_pilot/). PPO navigates where A2C at these budgets stops at the
  # nearest view (eval/objnav/README.md).
  algo: tuple = option(("ppo",), "algorithms to train, comma-separated: a2c, ppo")
  agent: tuple = option(
    ("mgrl",),
    f"agents to train with each algorithm, comma-separated: {', '.join(AGENTS)} "
    "(plain: no graph; 'a2c' is its old name)",
  )
  seeds: int = option(1, "independent agents per algorithm, trained in one vmapped program", min=1)
  envs: int = option(128, "auto-resetting envs per seed (the batch --devices shards)", min=1)
  rollout: int = option(20, "env steps per rollout (A3C's t_max)", min=1)
  env_steps: int = option(2_000_000, "training env steps per seed", min=1)
  learning: Learning = option(factory=lambda: Learning(anneal=True, shuffle_blocks=2))
  network: Network = option(factory=lambda: Network(target="word"))
  # -1: a false Done costs what 100 steps of search do, so giving up early stops paying (chosen on validation:
  # eval/objnav/README.md, "The false-Done penalty, measured")
  false_done: float = option(
    -1.0, "training reward added to a Done without the target in view (SAVN: 0; negative: a penalty)"
  )
  progress: float = option(
    0.0,
    "training reward per metre nearer the nearest success viewpoint (Habitat's ObjectNav reward, 1 there; 0: "
    "SAVN's sparse reward alone)",
  )
  done_bias: float = option(0.0, "initial bias of the Done logit (negative: a fresh policy calls Done less often)")
  scenes: Scenes = option(factory=Scenes)
  # MGRL: an edge once a pair is seen close at consecutive steps 1,000 times (about once per 4,000 env steps of a
  # seed), fixed before the graph comparison ran
  priors: Priors = option(factory=lambda: Priors(structure_count=1000))
  eval_episodes: int = option(
    500, "evaluation episodes per split (each seed meets the same ones; 0: train only)", min=0
  )
  c_twin_episodes: int = option(100, "unseen_scenes episodes per seed replayed on the MuJoCo C twin (0: skip)", min=0)
  trajectories: int = option(6, "episodes of the best agent drawn in trajectories.png", min=0)
  video: int = option(2, "episodes of the best agent played in video.gif (0: none)", min=0)
  pilot_gate: float = option(
    0.0,
    "the 95 % lower bound of the first run's validation success (actions sampled from the policy) must reach this "
    "before the other runs train and any comparison is made (0: no gate)",
  )


def validate(cfg: ObjNavConfig, spec: SceneSpec) -> None:
  """SpecError (one line) naming the first impossible setting."""
  bad = [a for a in cfg.algo if a not in ALGOS]
  if bad or not cfg.algo:
    raise SpecError(f"--algo {(bad or [''])[0]!r} is unknown (choose from {', '.join(ALGOS)})")
  bad = [a for a in cfg.agent if canonical_agent(a) not in AGENTS]
  if bad or not cfg.agent:
    raise SpecError(f"--agent {(bad or [''])[0]!r} is unknown (choose from {', '.join(AGENTS)})")
  for flag, names in (("--algo", cfg.algo), ("--agent", tuple(map(canonical_agent, cfg.agent)))):
    if len(set(names)) < len(names):
      raise SpecError(f"{flag} names {next(n for n in names if names.count(n) > 1)!r} twice")
  P = cfg.priors
  if not (0 < P.room_threshold <= 1 and 0 < P.near_threshold <= 1 and 0 <= P.min_share_of_houses < 1):
    raise SpecError("--room-threshold and --near-threshold must lie in (0, 1], --min-share-of-houses in [0, 1)")
  if "ppo" in cfg.algo and minibatch_error(cfg.learning, cfg.envs):
    raise SpecError(minibatch_error(cfg.learning, cfg.envs))
  if cfg.scenes.unseen_seed < cfg.scenes.pool:
    raise SpecError(
      f"--unseen-seed {cfg.scenes.unseen_seed} must be at least --pool {cfg.scenes.pool}: the "
      "unseen splits would share training houses"
    )
  check_splits(cfg.scenes, cfg.eval_episodes)
  if not 0 <= cfg.pilot_gate <= 1 or (cfg.pilot_gate and VALIDATION not in cfg.scenes.splits):
    raise SpecError(f"--pilot-gate {cfg.pilot_gate} must lie in [0, 1] and needs the validation split")
  if cfg.pilot_gate and cfg.eval_episodes < 2:
    raise SpecError("--pilot-gate needs an interval: at least 2 evaluation episodes (--eval-episodes)")
  if cfg.false_done > 0:
    raise SpecError(f"--false-done {cfg.false_done}: a reward for a false Done would pay for giving up (use <= 0)")
  if cfg.scenes.train_tasks not in TRAIN_TASKS:
    raise SpecError(f"--train-tasks {cfg.scenes.train_tasks!r} is unknown (choose from {', '.join(TRAIN_TASKS)})")
  error = learning_error(cfg.learning)
  if error:
    raise SpecError(error)
  spec.ruleset(cfg.scenes.ruleset)
  held_out(spec, cfg.scenes.held_out_targets)
  check_navigable(cfg.scenes, spec)


def check_splits(sc: Scenes, episodes: int) -> None:
  """SpecError unless the splits named exist, once each, and the validation houses are neither training nor test
  houses (each split spans `episodes` × `search_tries` layout seeds)."""
  bad = [s for s in sc.splits if s not in EVAL_SPLITS]
  if bad or not sc.splits or len(set(sc.splits)) < len(sc.splits):
    name = (bad or [s for s in sc.splits if sc.splits.count(s) > 1] or [""])[0]
    raise SpecError(f"--splits {name!r} is unknown or named twice (choose from {', '.join(EVAL_SPLITS)})")
  if VALIDATION not in sc.splits:
    return
  v, u, span = sc.validation_seed, sc.unseen_seed, episodes * sc.search_tries
  if v < sc.pool:
    raise SpecError(f"--validation-seed {v} must be at least --pool {sc.pool}: validation would use training houses")
  if v < u + span and u < v + span:
    raise SpecError(
      f"--validation-seed {v}: its houses overlap the test houses from --unseen-seed {u} "
      f"(each split spans {span} layout seeds: --eval-episodes × --search-tries)"
    )


NAVIGABLE_PROBE = 32  # evaluation tasks drawn from the unseen houses to check that --min-moves can be met


def check_navigable(sc: Scenes, spec: SceneSpec) -> None:
  """SpecError unless NAVIGABLE_PROBE tasks that need a search (at least `min_moves` moves, the target out of view)
  are found among NAVIGABLE_PROBE × `search_tries` unseen houses (a minimum no house satisfies, or too rare)."""
  if not sc.min_moves:
    return
  env = ObjectNav(spec, spec.ruleset(sc.ruleset))
  allowed = ~held_out(spec, sc.held_out_targets)

  def probe():
    tasks, found = navigable_tasks(env, sc.unseen_seed, NAVIGABLE_PROBE, allowed, sc.min_moves, sc.search_tries)
    return found, jax.vmap(lambda p: task_distance(env, p)[0])(tasks)

  found, moves = (np.asarray(x) for x in jax.jit(probe)())
  houses = NAVIGABLE_PROBE * sc.search_tries
  if not found.any():
    raise SpecError(
      f"--min-moves {sc.min_moves}: none of {houses} unseen houses has a task that far with its target out of view "
      f"(the farthest: {int(np.max(moves))} moves)"
    )
  if not found.all():
    raise SpecError(
      f"--min-moves {sc.min_moves}: only {int(found.sum())} of {houses} unseen houses have a task that far with "
      f"its target out of view, fewer than 1 in {sc.search_tries} (raise --search-tries or lower --min-moves)"
    )


def savn_methods(names) -> list:
  """[(name, agent, adapts)] of SAVN run names: an agent of AGENTS (episodic A2C, no adaptation), the same with
  `_savn` (it adapts while it navigates), or `savn` (the plain network adapting: SAVN itself); ValueError if
  unknown."""
  out = []
  for name in names:
    agent, adapts = (
      ("plain", True) if name == "savn" else (name[:-5], True) if name.endswith("_savn") else (name, False)
    )
    agent = canonical_agent(agent)
    if agent not in AGENTS:
      raise ValueError(name)
    out.append((name, agent, adapts))
  return out


@dataclasses.dataclass(frozen=True)
class SavnConfig:
  """SAVN and distil-adapt on objnav: episodic A2C agents, some adapting every few steps with SAVN's learned loss,
  meta-trained in the batched MJX houses and scored on the three splits adapting as they go."""

  # the default: SAVN against its own fine-tune (distil-adapt's Table 1, five runs, is train/objnav_savn.toml's)
  agent: tuple = option(
    ("a2c", "savn"),
    "runs, comma-separated: an agent (" + ", ".join(AGENTS) + "), the same with "
    "_savn (it adapts), or savn (the plain network adapting)",
  )
  seeds: int = option(1, "independent agents per run, trained in one vmapped program", min=1)
  envs: int = option(64, "episodes per meta-update, each adapting its own copy of the parameters", min=1)
  episodes: int = option(4096, "meta-training episodes per seed", min=1)
  adapt_every: int = option(6, "env steps between inner steps (SAVN: 6)", min=1)
  adaptations: int = option(4, "inner steps per episode at most (distil-adapt: 4)", min=0)
  inner_lr: float = option(0.01, "inner SGD step size α (distil-adapt: 0.01)")
  first_order: bool = option(False, "drop the second-order terms of the meta-gradient (SAVN keeps them)")
  start_steps: int = option(
    0,
    "PPO env steps per seed that train each run's network (the objnav study's PPO) before its meta-training "
    "starts from it (0: start from --start-from)",
    min=0,
  )
  start_from: str = option(
    PACKAGED_START,
    "with --start-steps 0: the trained objnav run (or checkpoint) whose plain network the runs start from, each seed "
    f"from its first seed ({PACKAGED_START}: jaxnav's packaged PPO agent; '': a fresh network)",
  )
  start_envs: int = option(128, "the PPO start's auto-resetting envs per seed", min=1)
  start_false_done: float = option(-1.0, "the PPO start's training reward for a Done without the target in view")
  start_anneal: bool = option(
    True, "the PPO start's learning rate falls linearly to 0 (the graph comparison's learner, chosen on validation)"
  )
  pilot_gate: float = option(
    0.0,
    "the 95 % lower bound of the plain network's PPO start's validation success (actions sampled from the policy) "
    "must reach this before any meta-training (0: no gate)",
  )
  learning: Learning = option(factory=Learning)
  network: Network = option(factory=Network)
  scenes: Scenes = option(factory=lambda: Scenes(train_horizon=60))
  priors: Priors = option(factory=Priors)
  eval_episodes: int = option(
    200, "evaluation episodes per split (each seed meets the same ones; 0: train only)", min=0
  )
  trajectories: int = option(6, "sample episodes drawn in trajectories.png", min=0)

  @property
  def updates(self) -> int:
    return max(1, self.episodes // self.envs)


def start_config(cfg) -> ObjNavConfig:
  """The objnav study's PPO (rollouts of 20, PPO's learning settings) that trains a meta-learner's start (SAVN's or
  text-MAML's config): the config's seeds, network, houses and priors, `start_envs` envs, `start_steps` per seed."""
  return dataclasses.replace(
    ObjNavConfig(),
    algo=("ppo",),
    agent=("plain",),  # as the start's checkpoints record it (the starts name their networks themselves)
    learning=Learning(anneal=cfg.start_anneal),  # PPO's own settings (the graph comparison's learner: annealed)
    seeds=cfg.maml.seeds if hasattr(cfg, "maml") else cfg.seeds,
    envs=cfg.start_envs,
    env_steps=max(cfg.start_steps, 1),
    false_done=cfg.start_false_done,
    network=cfg.network,
    scenes=cfg.scenes,
    priors=cfg.priors,
    eval_episodes=cfg.eval_episodes,
    c_twin_episodes=0,
    trajectories=0,
    video=0,
    pilot_gate=cfg.pilot_gate,
  )


def validate_savn(cfg: SavnConfig, spec: SceneSpec) -> None:
  """SpecError (one line) naming the first impossible setting."""
  if cfg.learning.anneal:
    raise SpecError("--anneal: the meta-training keeps SAVN's constant learning rate (the on-policy trainer anneals)")
  try:
    savn_methods(cfg.agent)
  except ValueError as e:
    raise SpecError(
      f"--agent {str(e)!r} is unknown (choose from {', '.join(AGENTS)}, each optionally with _savn, or savn)"
    ) from None
  if not cfg.agent or len(set(cfg.agent)) < len(cfg.agent):
    raise SpecError("--agent must name each run once")
  if cfg.network.core != "lstm":
    raise SpecError("--core ff: SAVN's learned loss reads the LSTM's hidden state (use --core lstm)")
  if not cfg.inner_lr > 0:
    raise SpecError("--inner-lr must be positive")
  need = cfg.adapt_every * cfg.adaptations
  for flag, horizon in (("--train-horizon", cfg.scenes.train_horizon), ("--eval-horizon", cfg.scenes.eval_horizon)):
    if horizon < need:
      raise SpecError(
        f"{flag} {horizon} is shorter than --adaptations {cfg.adaptations} x --adapt-every {cfg.adapt_every} steps"
      )
  if cfg.pilot_gate and not (cfg.start_steps and "plain" in [agent for _, agent, _ in savn_methods(cfg.agent)]):
    raise SpecError("--pilot-gate gates the plain network's PPO start: it needs --start-steps > 0 and a plain run")
  if not cfg.start_steps and cfg.start_from:
    other = [name for name, agent, _ in savn_methods(cfg.agent) if agent != "plain"]
    if other:
      raise SpecError(
        f"--start-from {cfg.start_from} starts the plain network: --agent {other[0]} needs --start-steps > 0 (its "
        "own PPO start) or --start-from ''"
      )
  if cfg.start_steps:  # the start's own PPO settings, and the meta-training's
    validate(start_config(cfg), spec)
    error = learning_error(cfg.learning)
    if error:
      raise SpecError(error)
    return
  validate(
    dataclasses.replace(
      ObjNavConfig(),
      learning=cfg.learning,
      network=cfg.network,
      scenes=cfg.scenes,
      priors=cfg.priors,
      eval_episodes=cfg.eval_episodes,
    ),
    spec,
  )


SUCCESS_SETTINGS = {  # how a text-MAML episode succeeds (MetaConfig.success)
  "done": "success by a Done with the target in view",
  "auto": "success on sight (the target in view within the distance ends the episode; no Done action)",
}


@dataclasses.dataclass(frozen=True)
class MetaConfig:
  """text-MAML on objnav: tasks (scene type, target), Algorithm 1's meta-training and Algorithm 2's adaptation."""

  model_seed: int = option(0, "scene type k's placement model is random_ruleset(spec, seed + k)", min=0)
  model_support: str = option("keys", "rule set whose target-landmark pairs the placement models keep ('' = any)")
  houses: int = option(
    64, "houses per scene type (training; the test and validation houses are as many new ones)", min=1
  )
  maml: Settings = option(
    factory=lambda: Settings(
      seeds=1,
      train_models=4,
      unseen_models=2,
      iterations=50,  # two chunks of --log-every 25: one compilation of each program
      meta_batch=8,
      trajectories=8,
      inner_lr=0.05,
      outer_lr=5e-4,
      adapt_updates=3,
      task_episodes=16,
    )
  )
  adapt_lrs: tuple = option(
    (),
    "Algorithm 2's step sizes α, comma-separated: finetune's and maml's chosen among them on validation, each "
    "seed's own (empty: --inner-lr, and maml's meta-learnt one)",
  )
  adapt_stop: str = option(
    "last",
    "where Algorithm 2 stops: last (after --adapt-updates) or validation (at the score, every --score-every updates "
    "up to --adapt-updates, whose success on the task's episodes in validation houses is best: the first of equals)",
    choices=("last", "validation"),
  )
  success: tuple = option(
    ("done",),
    "success settings, each meta-trained and scored on its own, comma-separated: done (a Done with the target in "
    "view: SAVN's) and auto (the target coming into view within the distance, no Done action: text-MAML's, MGRL's)",
  )
  start_steps: int = option(
    0,
    "PPO env steps per seed that train the network (the objnav study's PPO, in its houses) before the meta-training "
    "and the plain agent start from it (0: start from --start-from); the auto setting plays the start without Done",
    min=0,
  )
  start_from: str = option(
    PACKAGED_START,
    "with --start-steps 0: the trained objnav run (or checkpoint) whose plain network the meta-training and the "
    f"plain agent start from, each seed from its first seed ({PACKAGED_START}: jaxnav's packaged PPO agent; '': a "
    "fresh network)",
  )
  start_envs: int = option(128, "the PPO start's auto-resetting envs per seed", min=1)
  start_false_done: float = option(-1.0, "the PPO start's training reward for a Done without the target in view")
  start_anneal: bool = option(
    True, "the PPO start's learning rate falls linearly to 0 (the graph comparison's learner, chosen on validation)"
  )
  pilot_gate: float = option(
    0.0,
    "the 95 % lower bound of the PPO start's validation success (actions sampled from the policy) must reach this "
    "before any meta-training (0: no gate)",
  )
  eval_episodes: int = option(200, "the PPO start's evaluation episodes (the pilot gate's validation)", min=1)
  grid_inner_lr: tuple = option((), "the grid search's alphas, comma-separated (empty: no grid)")
  grid_outer_lr: tuple = option((), "the grid search's betas, comma-separated")
  grid_iterations: tuple = option((), "the grid search's N: meta-updates at which each (alpha, beta) is scored")
  learning: Learning = option(factory=Learning)
  network: Network = option(factory=Network)
  # the start's PPO trains in the objnav study's pool; text-MAML plays its own houses for train_horizon steps
  scenes: Scenes = option(factory=Scenes)
  priors: Priors = option(factory=lambda: Priors(prior_houses=1))


def grid_points(cfg: MetaConfig) -> tuple[list, list, list]:
  """The grid's (alphas, betas, Ns) as numbers; ValueError naming a malformed entry."""
  return (
    [float(a) for a in cfg.grid_inner_lr],
    [float(b) for b in cfg.grid_outer_lr],
    sorted(int(n) for n in cfg.grid_iterations),
  )


def validate_meta(cfg: MetaConfig, spec: SceneSpec) -> None:
  """SpecError (one line) naming the first impossible setting."""
  if cfg.learning.anneal:
    raise SpecError(
      "--anneal: text-MAML's meta-training keeps a constant learning rate (the on-policy trainer anneals)"
    )
  if not (cfg.maml.inner_lr > 0 and cfg.maml.outer_lr > 0):
    raise SpecError("--inner-lr and --outer-lr must be positive")
  try:
    lrs = [float(a) for a in cfg.adapt_lrs]
  except ValueError as e:
    raise SpecError(f"--adapt-lrs takes numbers ({e})") from None
  if any(a <= 0 for a in lrs):
    raise SpecError("--adapt-lrs must be positive")
  if error := text_maml.settings_error(cfg.maml):
    raise SpecError(error)
  try:
    alphas, betas, ns = grid_points(cfg)
  except ValueError as e:
    raise SpecError(f"--grid-inner-lr, --grid-outer-lr and --grid-iterations take numbers ({e})") from None
  if bool(alphas) + bool(betas) + bool(ns) not in (0, 3):
    raise SpecError("--grid-inner-lr, --grid-outer-lr and --grid-iterations come together (or none)")
  if any(a <= 0 for a in alphas + betas) or any(n < 1 for n in ns):
    raise SpecError("the grid's learning rates must be positive and its N at least 1")
  if cfg.model_support:
    spec.ruleset(cfg.model_support)
  if cfg.network.core != "lstm":
    raise SpecError("--core ff is not supported by the episodic trainers (use --core lstm)")
  bad = [x for x in cfg.success if x not in SUCCESS_SETTINGS or cfg.success.count(x) > 1]
  if bad or not cfg.success:
    raise SpecError(
      f"--success {(bad or [''])[0]!r}: name each of {', '.join(SUCCESS_SETTINGS)} at most once, at least one"
    )
  if cfg.pilot_gate and not cfg.start_steps:
    raise SpecError("--pilot-gate gates the network's PPO start: it needs --start-steps > 0")
  if cfg.start_steps:
    validate(start_config(cfg), spec)
  scenes = dataclasses.replace(cfg.scenes, min_moves=0)  # the study's splits' probe: text-MAML's houses are below
  validate(
    dataclasses.replace(ObjNavConfig(), learning=cfg.learning, network=cfg.network, scenes=scenes, priors=cfg.priors),
    spec,
  )
  check_searchable(cfg, spec)


def check_searchable(cfg: MetaConfig, spec: SceneSpec, test_search=None, val_search=None) -> None:
  """SpecError unless every scenario (and, with a grid or --adapt-lrs, the validation tasks) has a task some house
  of which needs a search (the scores' episodes: at least `min_moves` moves, the target out of view; with
  --adapt-stop validation, in the validation houses too), in the run's test and validation houses' `search` (M, H,
  T), or else in a probe draw (the flags' check, before the run's draws)."""
  from jaxnav.tasks.objnav import maml
  from jaxnav.tasks.objnav.trainer import make_env

  if test_search is None:  # the run's own draw program, so that the run finds it in the compile cache
    env = make_env(cfg, spec, cfg.scenes.train_horizon)
    test_search = val_search = jax.jit(partial(maml.houses, cfg, env))(jax.random.key(0)).search
  seen, unseen = text_maml.seen_models(cfg.maml), maml.unseen_targets(spec, cfg)
  sets = text_maml.scenarios(maml.SCENARIOS, seen, unseen)
  if cfg.grid_inner_lr or cfg.adapt_lrs:
    sets["validation"] = (seen, ~unseen)
  if cfg.adapt_stop == "validation":  # a test task also needs validation episodes (maml.test_hosts)
    test_search = np.asarray(test_search) & np.asarray(val_search).any(1, keepdims=True)
  for name, (models, targets) in sets.items():
    search = np.asarray(val_search if name == "validation" else test_search)
    if not np.asarray(text_maml.task_weights(search, models, targets)).any():
      raise SpecError(
        f"--min-moves {cfg.scenes.min_moves}, --houses {cfg.houses}: no task of {name} has a house whose task needs "
        "a search (raise --houses or lower --min-moves)"
      )
