"""jaxnav: object-goal navigation with semantic graph priors, in pure JAX and MuJoCo MJX."""

import gymnasium as _gym

from jaxnav.layout import Layout, make_generator, make_grid, sample_layout
from jaxnav.spec import SceneSpec, SpecError, default_spec, load_spec, random_ruleset

__version__ = "0.1.0"
__all__ = [
  "Layout",
  "SceneSpec",
  "SpecError",
  "default_spec",
  "load_spec",
  "make_generator",
  "make_grid",
  "random_ruleset",
  "sample_layout",
]

_gym.register(
  id="jaxnav/ObjectNav-v0",
  entry_point="jaxnav.wrappers.gym:ObjectNavGym",
  vector_entry_point="jaxnav.wrappers.gym:ObjectNavVector",
)
