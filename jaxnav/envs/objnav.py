"""Embodied object-goal navigation on MJX: discrete actions, semantic ray-scan observations, SAVN's reward (and
Habitat's progress term beside it)."""

import jax
import jax.numpy as jnp

from jaxnav import geodesic, struct
from jaxnav import layout as layout_lib
from jaxnav import world as world_lib
from jaxnav.mjx import mjx
from jaxnav.spec import SceneSpec, default_spec

ACTIONS = ("move_ahead", "turn_left", "turn_right", "done")
MOVE, LEFT, RIGHT, DONE = range(4)
STEP_PENALTY = -0.01  # SAVN (Wortsman et al. 2019): -0.01 per step, +5 on Done with the target visible
SUCCESS_REWARD = 5.0
MAX_HOUSE_DRAWS = 32  # a bound, so a spec whose rules can never place a target still compiles to a finite loop


@struct.dataclass
class EnvParams:
  """One task: a house and the target class to find. vmap over these for a batch of tasks."""

  layout: layout_lib.Layout
  geoms: world_lib.Geoms
  target: jax.Array  # () int32 index into spec.target_names


@struct.dataclass
class EnvState:
  data: mjx.Data
  t: jax.Array  # () int32 steps taken
  visible: jax.Array  # () bool, target visible in the last observation (what Done is judged on)


class ObjectNav:
  """ObjectNav in a generated house: `reset` and `step` only (batching and auto-reset: jaxnav.wrappers.autoreset).
  All methods are pure functions of their arguments (self is static).

  Houses come from `generator(key) -> Layout` (default: the spec's sampler under placement model `rules`); a
  fixed one (`jaxnav.layout.fixed_generator`) gives tests a deterministic house. `false_done` is added to the
  reward of a Done without the target in view (0: SAVN's reward; negative: a penalty that never points towards the
  target). `auto_success`: an episode succeeds (and ends) the moment the target comes into view within the
  distance, judged on the view after the step (`false_done` unused; a target in view at the spawn succeeds on the
  first step that keeps it there), Done stays put like any other non-move (text-MAML's and MGRL's success; the
  policy that has no Done action is the network's: jaxnav.tasks.objnav.trainer.without_done). `progress` adds
  that many reward units per metre the step brought the robot nearer its nearest success viewpoint (negative when
  it moved away): Habitat's ObjectNav reward (Batra et al. 2020) on top of SAVN's; 0 keeps SAVN's sparse one.
  """

  def __init__(
    self,
    spec: SceneSpec | None = None,
    rules=None,
    generator=None,
    false_done: float = 0.0,
    auto_success=False,
    progress: float = 0.0,
  ):
    self.false_done = false_done  # added to the reward of a Done without the target in view (SAVN: 0)
    self.progress = progress  # reward per metre nearer the nearest success viewpoint (Habitat; SAVN: 0)
    self.auto_success = auto_success
    self.spec = spec if spec is not None else default_spec()
    self.rules = jnp.asarray(self.spec.ruleset("keys") if rules is None else rules, jnp.float32)
    self.generator = generator if generator is not None else layout_lib.make_generator(self.spec, self.rules)
    self.world = world_lib.make_world(self.spec)
    self.num_classes = len(self.spec.class_names)
    self.num_actions = len(ACTIONS)
    self.target_names = self.spec.target_names  # what params.target indexes (RoomNav: room types)

  # ------------------------------------------------------------------ tasks
  def sample_params(self, key: jax.Array, allowed: jax.Array | None = None) -> EnvParams:
    """A fresh house and a target class that it contains, among the `allowed` classes ((T,) bool; None: all); a
    house with no such target is drawn again, up to MAX_HOUSE_DRAWS times (a spec whose rules never place one
    keeps the last)."""
    k_first, k_redraw, k_target = jax.random.split(key, 3)
    allowed = jnp.ones(self.spec.num_targets, bool) if allowed is None else jnp.asarray(allowed, bool)

    def candidates(layout):
      return layout.target_mask & allowed[jnp.maximum(layout.target_class, 0)]

    layout = self.draw_house(k_first, k_redraw, candidates)
    slot = layout_lib.categorical(k_target, candidates(layout).astype(jnp.float32))
    return EnvParams(
      layout=layout, geoms=world_lib.layout_geoms(self.spec, layout), target=jnp.maximum(layout.target_class[slot], 0)
    )

  def draw_house(self, k_first: jax.Array, k_redraw: jax.Array, candidates):
    """A house from the generator, drawn again while `candidates(layout)` ((T,) bool) holds none, up to
    MAX_HOUSE_DRAWS times (a spec that never satisfies it keeps the last, so the loop is finite)."""

    def redraw(carry):
      k, tries, _ = carry
      k, k_house = jax.random.split(k)
      return k, tries + 1, self.generator(k_house)

    _, _, layout = jax.lax.while_loop(
      lambda c: ~candidates(c[2]).any() & (c[1] < MAX_HOUSE_DRAWS),
      redraw,
      (k_redraw, jnp.int32(1), self.generator(k_first)),
    )
    return layout

  # ------------------------------------------------------------------ dynamics
  def pose(self, state: EnvState) -> jax.Array:
    """(3,) the robot's x, y, yaw."""
    return state.data.qpos[:3]

  def reset(self, key: jax.Array, params: EnvParams):
    del key  # the spawn pose is part of the layout
    data = world_lib.reset_data(self.world, params.layout.spawn)
    obs, visible = self.observe(data, params)
    return obs, EnvState(data=data, t=jnp.zeros((), jnp.int32), visible=visible)

  def step(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams):
    del key  # the dynamics are deterministic
    data, state, reward, done, info = self._transition(params, state, action)
    obs, visible = self.observe(data, params)
    if self.auto_success:  # judged on the view after the step, whatever the action
      reward = STEP_PENALTY + jnp.where(visible, SUCCESS_REWARD, 0.0)
      done = visible | (state.t >= self.spec.actions["max_steps"])
      info = {**info, "success": visible, "truncated": done & ~visible}
    if self.progress:  # a difference of potentials: over an episode it sums to the metres gained, whatever the path
      before, after = (geodesic.success_distance(self.spec, params, q[:2]) for q in (self.pose(state), data.qpos))
      gained = jnp.where(jnp.isfinite(before) & jnp.isfinite(after), before - after, 0.0)  # inf: no way in
      reward = reward + self.progress * gained
    return obs, state.replace(data=data, visible=visible), reward, done, info

  def _drive(self, params: EnvParams, state: EnvState, action):
    """The world after a move ahead or a turn (any other action stays put), from the pose (3,) before it."""
    a, pose = self.spec.actions, state.data.qpos[:3]
    turn = jnp.deg2rad(a["turn_deg"])
    heading = jnp.array([jnp.cos(pose[2]), jnp.sin(pose[2])])
    move = jnp.where(action == MOVE, a["move_distance"], 0.0)
    yaw = pose[2] + jnp.where(action == LEFT, turn, 0.0) - jnp.where(action == RIGHT, turn, 0.0)
    goal = jnp.concatenate([pose[:2] + move * heading, yaw[None]])
    return world_lib.drive(self.world, params.geoms, state.data, goal)

  def _transition(self, params: EnvParams, state: EnvState, action):
    a = self.spec.actions
    data = self._drive(params, state, action)
    t = state.t + 1
    success = (action == DONE) & state.visible
    reward = STEP_PENALTY + jnp.where(success, SUCCESS_REWARD, jnp.where(action == DONE, self.false_done, 0.0))
    done = (action == DONE) | (t >= a["max_steps"])
    info = {"success": success, "truncated": done & (action != DONE), "pose": data.qpos[:3], "steps": t}
    return data, state.replace(t=t), reward, done, info

  # ------------------------------------------------------------------ observation
  def observe(self, data, params: EnvParams):
    """Semantic scan -> observation dict, and whether the target is visible within SAVN's distance."""
    depth, cls = world_lib.ray_scan(self.spec, params.geoms, data.qpos[:3])
    target_cls = 2 + self.spec.num_furniture + params.target
    visible = ((cls == target_cls) & (depth <= self.spec.sensor["visible_distance"])).any()
    obs = {
      "depth": depth,  # (R,) metres
      "classes": cls,  # (R,) class ids
      "views": world_lib.view_classes(cls, self.num_classes),  # (3, classes) left/front/right
      "room": world_lib.room_bits(self.spec, params.layout, data.qpos[:2]),  # (K,) BRM's signal
      "target": params.target,
    }  # () target index
    return obs, visible
