"""The objnav task's config: the random-agent baseline in the batched MJX env."""
import dataclasses

from jaxnav.config import option


@dataclasses.dataclass(frozen=True)
class ObjNavConfig:
  envs: int = option(256, "environments stepped together in one jitted batch", min=1)
  episodes: int = option(512, "episodes to finish before stopping", min=1)
  chunk: int = option(25, "env steps per jitted call (progress is reported between)", min=1)
  pool: int = option(1024, "houses in the auto-reset pool", min=1)
  ruleset: str = option("keys", "placement rule set of the spec")
  maps: int = option(3, "top-down maps of the first houses to draw", min=0)


def validate(cfg: ObjNavConfig, spec) -> None:
  spec.ruleset(cfg.ruleset)  # SpecError naming an unknown rule set
