"""The keys task's configs — the study (Sünderhauf 2019) and text-MAML on it — each the one source of its flags."""

import dataclasses

from jaxnav.algos.text_maml import Settings
from jaxnav.config import option
from jaxnav.splits import HELD_OUT_TARGETS


@dataclasses.dataclass(frozen=True)
class Splits:
  """Which houses and targets a study trains on, and which it keeps for its held-out splits."""

  houses: int = option(32, "houses per placement model (the keys study: each agent's training houses)", min=1)
  # one per semantic group of the keys rules, so each has trained siblings near the same furniture
  held_out_targets: tuple = option(HELD_OUT_TARGETS, "comma-separated target classes kept for the unseen_targets split")
  model_seed: int = option(0, "placement model k is random_ruleset(spec, seed + k)", min=0)
  model_support: str = option(
    "keys", "rule set whose target-landmark pairs the placement models keep ('' = random pairs)"
  )


@dataclasses.dataclass(frozen=True)
class KeysConfig:
  """The keys study: GCN agents (placement models x initialisations) trained with REINFORCE, with and without
  proxy-task pre-training. Derived sizes are properties, never stored."""

  models: int = option(4, "hidden placement models (the paper: 20)", min=1)
  inits: int = option(2, "initialisations per model (the paper: 10)", min=1)
  train_episodes: int = option(1000, "training episodes per agent", min=1)
  episodes_per_update: int = option(2, "REINFORCE batch per Adam update (the paper: 1; see eval/keys/README.md)", min=1)
  lr: float = option(2e-3, "Adam learning rate (the paper: 1e-4, far slower here)")
  gamma: float = option(
    0.0, "discount of the REINFORCE returns (picks do not change the map: each pick's own reward is its credit)"
  )
  baseline_decay: float = option(0.9, "moving-average decay of the per-pick return baseline (0: no baseline)")
  entropy: float = option(
    0.3, "weight of the entropy bonus on the first pick (keeps confident wrong picks correctable)"
  )
  splits: Splits = option(factory=Splits)
  eval_episodes: int = option(
    250, "evaluation episodes per agent, split and policy (0: train only, for jaxnav.eval later)", min=0
  )
  embodied_agents: int = option(
    20, "the embodied check drives the MJX robot for the first this many agents' picks", min=1
  )
  embodied_episodes: int = option(
    10, "unseen houses per agent in which the MJX robot drives the picks (0: skip)", min=0
  )
  pretrain_steps: int = option(
    100, "proxy-task pre-training steps of the gcn_pretrained agents (0: train the plain agents only)", min=0
  )
  pretrain_batch: int = option(8, "proxy-task maps per pre-training step", min=1)
  pretrain_lr: float = option(1e-3, "Adam learning rate of the pre-training")
  pretrain_model_seed: int = option(1000, "the proxy task's houses come from this placement model", min=0)

  @property
  def agents(self) -> int:
    return self.models * self.inits

  @property
  def updates(self) -> int:
    return self.train_episodes // self.episodes_per_update


@dataclasses.dataclass(frozen=True)
class MamlConfig:
  """text-MAML on the keys task: meta-train (Algorithm 1) on (placement model, target) tasks, meta-adapt
  (Algorithm 2) in three scenarios, against fine-tuning, no adaptation and training from scratch."""

  # "" = each model draws its own target→landmark pairs, so a new model is a genuinely unfamiliar house
  # distribution (with "keys", as the keys study, models differ only in proportions: no adaptation is needed)
  splits: Splits = option(factory=lambda: Splits(model_support=""))
  maml: Settings = option(factory=Settings)
  entropy: float = option(0.1, "weight of the entropy bonus on the first pick")
  target_encoding: str = option("word", "targets as word vectors or one-hot codes", choices=("word", "onehot"))
  onehot_ablation: bool = option(False, "also run the study with one-hot targets (text-MAML's Our(oh) ablation)")
