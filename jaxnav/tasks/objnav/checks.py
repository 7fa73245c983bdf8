"""The objnav configs' checks: SpecError (one line) naming the first impossible setting, part by part; where a
setting can only be judged on houses (evaluation tasks that need a search), by a jitted probe draw."""

import dataclasses
from functools import partial

import jax
import numpy as np

from jaxnav.algos import text_maml
from jaxnav.algos.on_policy import ALGOS, Learning, learning_error, minibatch_error
from jaxnav.envs.objnav import ObjectNav
from jaxnav.nn.actor_critic import AGENTS, Network, canonical_agent
from jaxnav.priors import Priors
from jaxnav.spec import SceneSpec, SpecError
from jaxnav.splits import EVAL_SPLITS, VALIDATION, held_out, navigable_tasks, task_distance
from jaxnav.tasks.objnav import maml
from jaxnav.tasks.objnav.config import (
  SUCCESS_SETTINGS,
  TRAIN_TASKS,
  MetaConfig,
  ObjNavConfig,
  SavnConfig,
  Scenes,
  Start,
  grid_points,
  savn_methods,
  start_config,
)
from jaxnav.tasks.objnav.trainer import make_env


def validate(cfg: ObjNavConfig, spec: SceneSpec) -> None:
  """The objnav study's checks."""
  bad = [a for a in cfg.algo if a not in ALGOS]
  if bad or not cfg.algo:
    raise SpecError(f"--algo {(bad or [''])[0]!r} is unknown (choose from {', '.join(ALGOS)})")
  bad = [a for a in cfg.agent if canonical_agent(a) not in AGENTS]
  if bad or not cfg.agent:
    raise SpecError(f"--agent {(bad or [''])[0]!r} is unknown (choose from {', '.join(AGENTS)})")
  for flag, names in (("--algo", cfg.algo), ("--agent", tuple(map(canonical_agent, cfg.agent)))):
    if len(set(names)) < len(names):
      raise SpecError(f"{flag} names {next(n for n in names if names.count(n) > 1)!r} twice")
  check_priors(cfg.priors)
  if "ppo" in cfg.algo and minibatch_error(cfg.learning, cfg.envs):
    raise SpecError(minibatch_error(cfg.learning, cfg.envs))
  if not 0 <= cfg.pilot_gate <= 1 or (cfg.pilot_gate and VALIDATION not in cfg.scenes.splits):
    raise SpecError(f"--pilot-gate {cfg.pilot_gate} must lie in [0, 1] and needs the validation split")
  if cfg.pilot_gate and cfg.eval_episodes < 2:
    raise SpecError("--pilot-gate needs an interval: at least 2 evaluation episodes (--eval-episodes)")
  if cfg.false_done > 0:
    raise SpecError(f"--false-done {cfg.false_done}: a reward for a false Done would pay for giving up (use <= 0)")
  check_learning(cfg.learning)
  check_scenes(cfg.scenes, cfg.eval_episodes, spec)


def check_priors(p: Priors) -> None:
  if not (0 < p.room_threshold <= 1 and 0 < p.near_threshold <= 1 and 0 <= p.min_share_of_houses < 1):
    raise SpecError("--room-threshold and --near-threshold must lie in (0, 1], --min-share-of-houses in [0, 1)")


def check_learning(learning: Learning) -> None:
  error = learning_error(learning)
  if error:
    raise SpecError(error)


def check_scenes(sc: Scenes, episodes: int, spec: SceneSpec) -> None:
  """The houses' checks: the splits (check_splits), the training tasks, the rule set, the held-out targets and
  whether evaluation tasks that need a search exist (check_navigable)."""
  if sc.unseen_seed < sc.pool:
    raise SpecError(
      f"--unseen-seed {sc.unseen_seed} must be at least --pool {sc.pool}: the unseen splits would share training houses"
    )
  check_splits(sc, episodes)
  if sc.train_tasks not in TRAIN_TASKS:
    raise SpecError(f"--train-tasks {sc.train_tasks!r} is unknown (choose from {', '.join(TRAIN_TASKS)})")
  spec.ruleset(sc.ruleset)
  held_out(spec, sc.held_out_targets)
  check_navigable(sc, spec)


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


def check_episodic(learning: Learning, network: Network, what: str) -> None:
  """The episodic trainers' (SAVN's, text-MAML's) shared limits: a constant learning rate, the LSTM core."""
  if learning.anneal:
    raise SpecError(f"--anneal: {what} keeps a constant learning rate (the on-policy trainer anneals)")
  check_learning(learning)
  if network.core != "lstm":
    raise SpecError("--core ff: the episodic trainer reads the LSTM's hidden state (use --core lstm)")


def check_pilot_start(start: Start, plain: bool) -> None:
  """A meta-learner's start: the pilot gate needs a PPO start of the plain network (`plain`: a run has one)."""
  if start.pilot_gate and not (start.start_steps and plain):
    raise SpecError("--pilot-gate gates the plain network's PPO start: it needs --start-steps > 0 and a plain run")


def validate_savn(cfg: SavnConfig, spec: SceneSpec) -> None:
  """SAVN's checks."""
  check_episodic(cfg.learning, cfg.network, "the meta-training (SAVN's)")
  try:
    methods = savn_methods(cfg.agent)
  except ValueError as e:
    raise SpecError(
      f"--agent {str(e)!r} is unknown (choose from {', '.join(AGENTS)}, each optionally with _savn, or savn)"
    ) from None
  if not cfg.agent or len(set(cfg.agent)) < len(cfg.agent):
    raise SpecError("--agent must name each run once")
  if not cfg.inner_lr > 0:
    raise SpecError("--inner-lr must be positive")
  need = cfg.adapt_every * cfg.adaptations
  for flag, horizon in (("--train-horizon", cfg.scenes.train_horizon), ("--eval-horizon", cfg.scenes.eval_horizon)):
    if horizon < need:
      raise SpecError(
        f"{flag} {horizon} is shorter than --adaptations {cfg.adaptations} x --adapt-every {cfg.adapt_every} steps"
      )
  check_pilot_start(cfg.start, "plain" in [agent for _, agent, _ in methods])
  if not cfg.start.start_steps and cfg.start.start_from:
    other = [name for name, agent, _ in methods if agent != "plain"]
    if other:
      raise SpecError(
        f"--start-from {cfg.start.start_from} starts the plain network: --agent {other[0]} needs --start-steps > 0 "
        "(its own PPO start) or --start-from ''"
      )
  check_priors(cfg.priors)
  if cfg.start.start_steps:  # the start's own PPO settings (its houses are the run's)
    validate(start_config(cfg, cfg.seeds), spec)
  else:
    check_scenes(cfg.scenes, cfg.eval_episodes, spec)


def validate_meta(cfg: MetaConfig, spec: SceneSpec) -> None:
  """text-MAML's checks."""
  check_episodic(cfg.learning, cfg.network, "text-MAML's meta-training")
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
  bad = [x for x in cfg.success if x not in SUCCESS_SETTINGS or cfg.success.count(x) > 1]
  if bad or not cfg.success:
    raise SpecError(
      f"--success {(bad or [''])[0]!r}: name each of {', '.join(SUCCESS_SETTINGS)} at most once, at least one"
    )
  check_pilot_start(cfg.start, plain=True)
  check_priors(cfg.priors)
  if cfg.start.start_steps:
    validate(start_config(cfg, cfg.maml.seeds), spec)
  # the study's splits, without its probe: text-MAML's test houses are its own (check_searchable)
  check_scenes(dataclasses.replace(cfg.scenes, min_moves=0), cfg.eval_episodes, spec)
  check_searchable(cfg, spec)


def check_searchable(cfg: MetaConfig, spec: SceneSpec, test_search=None, val_search=None) -> None:
  """SpecError unless every scenario (and, with a grid or --adapt-lrs, the validation tasks) has a task some house
  of which needs a search (the scores' episodes: at least `min_moves` moves, the target out of view; with
  --adapt-stop validation, in the validation houses too), in the run's test and validation houses' `search` (M, H,
  T), or else in a probe draw (the flags' check, before the run's draws)."""
  if test_search is None:  # the run's own draw program, so that the run finds it in the compile cache
    env = make_env(cfg.scenes, spec, cfg.scenes.train_horizon)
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
