"""The objnav configs, built from parts (scenes, start, network, learning, priors): the study's (A2C, PPO agents in
the batched MJX houses), SAVN's and text-MAML's; their checks are checks.py's."""

import dataclasses

from jaxnav.algos.on_policy import Budget, Learning
from jaxnav.algos.text_maml import Settings
from jaxnav.config import option
from jaxnav.nn.actor_critic import AGENTS, Network, canonical_agent
from jaxnav.priors import Priors
from jaxnav.splits import EVAL_SPLITS, HELD_OUT_TARGETS, Houses

TRAIN_TASKS = ("full", "search")
PACKAGED_START = "objnav_ppo"  # jaxnav/weights/objnav_ppo: plain PPO with the cosine target, 4M env steps


@dataclasses.dataclass(frozen=True)
class Scenes(Houses):
  """The objnav study's houses and tasks: the splits' layout seeds (Houses), the held-out targets, how evaluation
  tasks are drawn and the episode limits."""

  held_out_targets: tuple = option(HELD_OUT_TARGETS, "comma-separated target classes kept for the unseen_targets split")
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
class Start:
  """Where a meta-learner's network starts (SAVN's, text-MAML's): its own PPO run (the objnav study's PPO) or a
  trained objnav run, and the pilot gate that run must pass before any meta-training."""

  start_steps: int = option(
    0,
    "PPO env steps per seed that train each run's network (the objnav study's PPO, in its houses) before the "
    "meta-training starts from it (text-MAML: its plain agent too; the auto setting plays the start without Done; "
    "0: start from --start-from)",
    min=0,
  )
  start_from: str = option(
    PACKAGED_START,
    "with --start-steps 0: the trained objnav run (or checkpoint) whose plain network the meta-training (and "
    f"text-MAML's plain agent) start from, each seed from its first seed ({PACKAGED_START}: jaxnav's packaged PPO "
    "agent; '': a fresh network)",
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
  seeds: int = option(
    1, "independent agents per algorithm, trained in one program (vmapped; in turn on a one-device CPU)", min=1
  )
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
  start: Start = option(factory=Start)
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
  start: Start = option(factory=Start)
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


def study_config(cfg: SavnConfig | MetaConfig, seeds: int, **fields) -> ObjNavConfig:
  """The objnav study's config over a meta-learner's `seeds` seeds, network, houses, priors and evaluation
  episodes, with `fields` set (no C twin and no video unless they say)."""
  shared = dict(network=cfg.network, scenes=cfg.scenes, priors=cfg.priors, eval_episodes=cfg.eval_episodes)
  return dataclasses.replace(ObjNavConfig(), **{**shared, "seeds": seeds, "c_twin_episodes": 0, "video": 0, **fields})


def start_config(cfg: SavnConfig | MetaConfig, seeds: int) -> ObjNavConfig:
  """The objnav study's PPO (rollouts of 20, PPO's learning settings) that trains a meta-learner's start (SAVN's or
  text-MAML's config): its Start's envs, steps per seed, false-Done reward, annealing and gate."""
  start = cfg.start
  return study_config(
    cfg,
    seeds,
    algo=("ppo",),
    agent=("plain",),  # as the start's checkpoints record it (the starts name their networks themselves)
    learning=Learning(anneal=start.start_anneal),  # PPO's own settings (the graph comparison's learner: annealed)
    envs=start.start_envs,
    env_steps=max(start.start_steps, 1),
    false_done=start.start_false_done,
    trajectories=0,
    pilot_gate=start.pilot_gate,
  )


def savn_scoring(cfg: SavnConfig) -> ObjNavConfig:
  """The objnav study's scoring of SAVN's runs (episodic A2C's), with their trajectories (the runs adapt while
  they play: no C twin, no video)."""
  return study_config(cfg, cfg.seeds, algo=("a2c",), trajectories=cfg.trajectories)
