"""The roomnav config's checks: SpecError (one line) naming the first impossible setting."""

from jaxnav.algos.on_policy import minibatch_error
from jaxnav.spec import SceneSpec, SpecError
from jaxnav.tasks.roomnav.config import RoomNavConfig


def validate(cfg: RoomNavConfig, spec: SceneSpec) -> None:
  """SpecError (one line) naming the first impossible setting."""
  try:
    ns, hs, bins, doors = cfg.n_values, cfg.h_values, cfg.bins, cfg.door_edges
  except ValueError as e:
    raise SpecError(f"--exploration-steps, --horizons, --distance-bins and --door-bins take numbers ({e})") from None
  if not doors or doors[0] != 1 or any(b <= a for a, b in zip(doors, doors[1:])):
    raise SpecError("--door-bins must be increasing door counts starting at 1 (a target room is at least a door away)")
  if not ns or not hs or min(ns + hs) < 1:
    raise SpecError("--exploration-steps and --horizons need at least one value, each at least 1")
  if len(bins) < 2 or any(b <= a for a, b in zip(bins, bins[1:])):
    raise SpecError("--distance-bins must be at least two increasing edges")
  if not (0 < cfg.psi0 < 1 and 0 < cfg.psi1 < 1):
    raise SpecError(f"--psi0 and --psi1 are probabilities in (0, 1), not {cfg.psi0} and {cfg.psi1}")
  if cfg.prior_houses > cfg.pool:
    raise SpecError(f"--prior-houses {cfg.prior_houses} exceeds --pool {cfg.pool}")
  if not (cfg.pool <= cfg.validation_seed and cfg.validation_seed + cfg.validation_episodes <= cfg.unseen_seed):
    raise SpecError(
      "layout seeds must not overlap: --pool <= --validation-seed and --validation-seed + "
      "--validation-episodes <= --unseen-seed"
    )
  if cfg.algo == "ppo" and minibatch_error(cfg.learning, cfg.envs):
    raise SpecError(minibatch_error(cfg.learning, cfg.envs))
  L, C = cfg.learning, cfg.controller
  if not (L.lr > 0 and C.controller_lr > 0 and 0 <= L.gamma <= 1 and 0 <= C.controller_gamma <= 1):
    raise SpecError("learning rates must be positive and discounts within [0, 1]")
  if spec.num_rooms < 2:
    raise SpecError("RoomNav needs at least two room types in the spec")
