"""The keys configs' checks: SpecError (one line) naming the first impossible setting."""

from jaxnav.algos import text_maml
from jaxnav.spec import SceneSpec, SpecError
from jaxnav.splits import held_out
from jaxnav.tasks.keys.config import KeysConfig, MamlConfig, Splits


def validate_splits(splits: Splits, spec: SceneSpec) -> None:
  held_out(spec, splits.held_out_targets, 1)
  if splits.model_support:
    spec.ruleset(splits.model_support)


def validate_keys(cfg: KeysConfig, spec: SceneSpec) -> None:
  """Raises SpecError naming the first impossible setting."""
  validate_splits(cfg.splits, spec)
  if cfg.train_episodes < cfg.episodes_per_update:
    raise SpecError("--train-episodes must be at least --episodes-per-update")
  if not (cfg.lr > 0 and 0 <= cfg.gamma <= 1 and 0 <= cfg.baseline_decay < 1 and cfg.entropy >= 0):
    raise SpecError("--lr must be positive, --gamma within [0, 1], --baseline-decay within [0, 1), --entropy >= 0")
  if not cfg.pretrain_lr > 0:
    raise SpecError("--pretrain-lr must be positive")


def validate_maml(cfg: MamlConfig, spec: SceneSpec) -> None:
  """Raises SpecError naming the first impossible setting."""
  validate_splits(cfg.splits, spec)
  if cfg.target_encoding not in ("word", "onehot"):
    raise SpecError(f"target encoding must be word or onehot, got {cfg.target_encoding!r}")
  if not (cfg.maml.inner_lr > 0 and cfg.maml.outer_lr > 0 and cfg.entropy >= 0):
    raise SpecError("--inner-lr and --outer-lr must be positive, --entropy >= 0")
  if error := text_maml.settings_error(cfg.maml):
    raise SpecError(error)
