"""MJX world: one fixed-capacity MJCF per spec, per-layout geom arrays, the robot's controller and its ray scan."""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxnav import struct
from jaxnav.collision import analytic_sphere_box
from jaxnav.layout import SLOTS_PER_ROOM, Layout, make_grid
from jaxnav.mjx import mjx
from jaxnav.spec import SceneSpec, SpecError

WALL_CLASS = 1  # class ids: 0 nothing, 1 wall, 2.. furniture, then targets (SceneSpec.class_names)
PARKED_Z = -50.0  # unused slots are parked far below the floor: no contact, no ray hit
PARKED_HALF = 0.01
TRACKING_RATE = 12.0  # velocity actuators: kv = rate * inertia, a 1/12 s time constant, stable under Euler


@struct.dataclass
class Geoms:
  """Per-layout values of the obstacle geoms (every geom but the floor and the robot). G obstacles."""

  pos: jax.Array  # (G, 3)
  size: jax.Array  # (G, 3) box half-extents
  cls: jax.Array  # (G,) semantic class id, 0 where parked


@functools.lru_cache(maxsize=None)
def geom_counts(spec: SceneSpec) -> dict:
  """Obstacle geoms per kind, in model order (geom 0 is the floor; they start at 1)."""
  grid = make_grid(spec)
  return dict(
    exterior=len(grid.ext_cell),
    interior=2 * grid.num_edges,
    furniture=grid.num_cells * SLOTS_PER_ROOM,
    targets=spec.target_slots,
  )


def solid_mask(spec: SceneSpec) -> np.ndarray:
  """(G,) True for the obstacles the robot can bump into: walls and furniture (targets are only seen)."""
  return np.arange(sum(geom_counts(spec).values())) < sum(geom_counts(spec).values()) - spec.target_slots


def layout_geoms(spec: SceneSpec, layout: Layout) -> Geoms:
  """Geom positions, sizes and classes of one layout, in the model's fixed geom order. Pure JAX."""
  grid = make_grid(spec)
  s, t, h = spec.cell_size, spec.wall_thickness, spec.wall_height
  active, door = layout.room_active, layout.door

  def wall(mid, vertical, offset, half_len, on):
    """Box for a wall piece centred `offset` along the wall from `mid`."""
    along = jnp.where(vertical[:, None], jnp.array([0.0, 1.0]), jnp.array([1.0, 0.0]))
    xy = jnp.asarray(mid, jnp.float32) + offset[:, None] * along
    half = jnp.where(
      vertical[:, None],
      jnp.stack([jnp.full_like(half_len, t / 2), half_len], -1),
      jnp.stack([half_len, jnp.full_like(half_len, t / 2)], -1),
    )
    return _place(xy, half, jnp.full(xy.shape[0], h / 2), on, WALL_CLASS)

  n_x = len(grid.ext_cell)
  ext = wall(
    grid.ext_mid, jnp.asarray(grid.ext_vertical), jnp.zeros(n_x), jnp.full(n_x, s / 2 + t / 2), active[grid.ext_cell]
  )
  # Interior wall e: one full-length piece, or two pieces either side of a centred door.
  ea, eb = grid.edge_cells.T
  walled = active[ea] | active[eb]
  vertical = jnp.asarray(grid.edge_vertical)
  piece = (s - spec.door_width) / 4 + t / 4  # half-length of a piece beside a door, sealing the far corner
  piece_off = (s + spec.door_width) / 4 + t / 4
  first = wall(grid.edge_mid, vertical, jnp.where(door, -piece_off, 0.0), jnp.where(door, piece, s / 2 + t / 2), walled)
  second = wall(grid.edge_mid, vertical, jnp.full(door.shape, piece_off), jnp.full(door.shape, piece), walled & door)
  f_height = jnp.asarray(spec.furniture_height, jnp.float32)[jnp.maximum(layout.furn_class, 0)]
  furn = _place(
    layout.furn_pos, layout.furn_half, f_height / 2, layout.furn_mask, 2 + jnp.maximum(layout.furn_class, 0)
  )
  hs = spec.target_half_size
  tgt = _place(
    layout.target_pos,
    jnp.full(layout.target_pos.shape, hs),
    jnp.full(spec.target_slots, hs),
    layout.target_mask,
    2 + spec.num_furniture + jnp.maximum(layout.target_class, 0),
  )
  parts = (ext, first, second, furn, tgt)
  return Geoms(*(jnp.concatenate([getattr(p, f) for p in parts]) for f in ("pos", "size", "cls")))


def _place(xy, half_xy, half_z, on, cls) -> Geoms:
  """Boxes standing on the floor; parked below it where `on` is False."""
  pos = jnp.concatenate([xy, half_z[:, None]], -1)
  size = jnp.concatenate([half_xy, half_z[:, None]], -1)
  parked = jnp.array([0.0, 0.0, PARKED_Z])
  return Geoms(
    pos=jnp.where(on[:, None], pos, parked),
    size=jnp.where(on[:, None], size, PARKED_HALF),
    cls=jnp.where(on, jnp.broadcast_to(cls, on.shape), 0).astype(jnp.int32),
  )


# --------------------------------------------------------------------------------------------- MJCF
def _fmt(v) -> str:
  return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def to_mjcf(spec: SceneSpec, geoms: Geoms | None = None, spawn=None, physics_only: bool = False) -> str:
  """The scene as standalone MJCF. With `geoms=None`, the fixed-capacity template with every slot parked.

  `physics_only` gives MJX's physics model instead: the robot and `physics.contact_proxies` boxes standing in
  for the obstacles it can touch (see `with_contact_proxies`); the scene itself is then only ray-cast.
  """
  counts = geom_counts(spec)
  n = sum(counts.values())
  if geoms is None:
    pos = np.tile([0.0, 0.0, PARKED_Z], (n, 1))
    size = np.full((n, 3), PARKED_HALF)
  else:
    pos, size = np.asarray(geoms.pos, np.float64), np.asarray(geoms.size, np.float64)
  r, phys = spec.robot, spec.physics
  rows, cols = spec.grid
  inertia = 0.4 * r["mass"] * r["radius"] ** 2
  lines = [
    f'<mujoco model="jaxnav-{spec.name}{"-physics" if physics_only else ""}">',
    f'  <option timestep="{phys["timestep"]}" integrator="Euler" iterations="{phys["iterations"]}" '
    f'ls_iterations="{phys["ls_iterations"]}" gravity="0 0 0"><flag eulerdamp="disable"/></option>',
    f'  <custom><numeric name="max_contact_points" data="{phys["max_contact_points"]}"/></custom>',
    '  <asset><material name="matte" rgba="1 1 1 1"/></asset>',
    '  <default><geom type="box" material="matte" contype="0" conaffinity="1" condim="1"/></default>',
    "  <worldbody>",
  ]
  if physics_only:
    lines += [
      f'    <geom name="proxy{i}" pos="0 0 {PARKED_Z}" size="{_fmt([PARKED_HALF] * 3)}"/>'
      for i in range(phys["contact_proxies"])
    ]
  else:
    lines.append(
      f'    <geom name="floor" type="plane" size="{cols * spec.cell_size} {rows * spec.cell_size} 0.1" '
      f'pos="{cols * spec.cell_size / 2} {rows * spec.cell_size / 2} 0" group="1" conaffinity="0"/>'
    )
    names = [f"{kind}{i}" for kind, k in counts.items() for i in range(k)]
    for i, name in enumerate(names):
      seen_only = ' conaffinity="0"' if i >= n - counts["targets"] else ""  # targets are never bumped into
      lines.append(f'    <geom name="{name}" pos="{_fmt(pos[i])}" size="{_fmt(size[i])}"{seen_only}/>')
  spawn = np.zeros(3) if spawn is None else np.asarray(spawn, np.float64)
  lines += [
    f'    <body name="robot" pos="0 0 {r["radius"]}">',
    '      <joint name="x" type="slide" axis="1 0 0"/>',
    '      <joint name="y" type="slide" axis="0 1 0"/>',
    '      <joint name="yaw" type="hinge" axis="0 0 1"/>',
    f'      <geom name="robot" type="sphere" size="{r["radius"]}" mass="{r["mass"]}" contype="1" '
    f'conaffinity="0" group="1"/>',
    "    </body>",
    "  </worldbody>",
    "  <actuator>",
    f'    <velocity joint="x" kv="{TRACKING_RATE * r["mass"]}"/>',
    f'    <velocity joint="y" kv="{TRACKING_RATE * r["mass"]}"/>',
    f'    <velocity joint="yaw" kv="{TRACKING_RATE * inertia:.9g}"/>',
    "  </actuator>",
    f'  <keyframe><key name="spawn" qpos="{_fmt(spawn)}"/></keyframe>',
    "</mujoco>",
  ]
  return "\n".join(lines) + "\n"


@struct.dataclass
class World:
  """The fixed part of MJX's physics model, shared by every layout: the robot among contact proxies, what
  mjx.step integrates. The scene itself (`to_mjcf`, what MuJoCo C loads) is only ray-cast, box by box
  (`ray_scan`), so MJX needs no model of it.
  """

  physics: mjx.Model
  physics_data: mjx.Data  # blank, copied at every reset
  spec: SceneSpec = struct.field(static=True)


def make_world(spec: SceneSpec) -> World:
  check_contact_proxies(spec)
  # on this process's own device: mjx's default is the first global one, which another process of a multi-host
  # run cannot address
  here = jax.local_devices()[0]
  physics = mjx.put_model(mujoco.MjModel.from_xml_string(to_mjcf(spec, physics_only=True)), device=here)
  return World(physics=physics, physics_data=mjx.make_data(physics, device=here), spec=spec)


def reset_data(world: World, pose: jax.Array) -> mjx.Data:
  """Fresh physics data with the robot at pose (x, y, yaw); mjx.step computes the rest."""
  return world.physics_data.replace(qpos=jnp.asarray(pose, jnp.float32))


# ----------------------------------------------------------------------------------------- robot
def velocity_command(pose: jax.Array, goal: jax.Array, robot: dict) -> jax.Array:
  """Go-to-pose controller: proportional world-frame velocity toward goal (x, y, yaw), saturated. (3,) -> (3,)"""
  err_xy = goal[:2] - pose[:2]
  v = robot["gain"] * err_xy
  speed = jnp.linalg.norm(v)
  v = v * jnp.minimum(1.0, robot["max_speed"] / jnp.maximum(speed, 1e-9))
  err_yaw = jnp.arctan2(jnp.sin(goal[2] - pose[2]), jnp.cos(goal[2] - pose[2]))
  w = jnp.clip(robot["gain"] * err_yaw, -robot["max_turn_rate"], robot["max_turn_rate"])
  return jnp.concatenate([v, w[None]])


def contact_reach(spec: SceneSpec) -> float:
  """How far from its start an env step's physics can bring the robot's surface, plus a safety margin."""
  p = spec.physics
  return spec.robot["radius"] + spec.robot["max_speed"] * p["timestep"] * p["substeps"] + 0.1


def _box_gap(xy: np.ndarray, pos: np.ndarray, half: np.ndarray) -> np.ndarray:
  """(P, B) distance from each point to each axis-aligned box's footprint (0 inside)."""
  return np.linalg.norm(np.maximum(np.abs(xy[:, None] - pos[None]) - half[None], 0.0), axis=-1)


@functools.lru_cache(maxsize=None)
def contact_bound(spec: SceneSpec, spacing: float = 0.05) -> int:
  """The most walls and furniture pieces that can lie within `contact_reach` of the robot in any house of `spec`.

  Computed from the geometry, not sampled houses: wall pieces of the densest houses (every cell a room, with a
  door in every interior wall or in none), and for furniture its corner-slot regions (the square of side
  `slot_extent` each slot's piece never leaves, whatever its size, turn and slide), counted at the points of a
  `spacing` grid near every robot position clear of the walls, the reach widened by the grid's half-diagonal.
  Doors are all-or-none: a house mixing them has the same pieces near each vertex and each door frame as one of
  the two, as long as door frames lie farther than the reach from grid vertices (true of the default spec).
  """
  grid = make_grid(spec)
  rows, cols = spec.grid
  reach = contact_reach(spec) + spacing / np.sqrt(2)
  x, y = np.meshgrid(
    np.arange(0, cols * spec.cell_size + spacing / 2, spacing),
    np.arange(0, rows * spec.cell_size + spacing / 2, spacing),
  )
  xy = np.stack([x.ravel(), y.ravel()], -1)
  inner = spec.slot_clearance + spec.slot_extent  # centre -> a slot's wall-side bound
  sign = np.tile(grid.slot_sign, (grid.num_cells, 1))
  centre = np.repeat(grid.cell_center, SLOTS_PER_ROOM, axis=0)
  region_pos = centre + sign * (spec.slot_clearance + inner) / 2
  region_half = np.full_like(region_pos, (inner - spec.slot_clearance) / 2)
  furniture = (_box_gap(xy, region_pos, region_half) < reach).sum(1)
  worst = 0
  n_slots, t = grid.num_cells * SLOTS_PER_ROOM, spec.target_slots
  place = jax.jit(layout_geoms, static_argnums=0)
  for door in (False, True):
    house = Layout(
      room_active=jnp.ones(grid.num_cells, bool),
      room_type=jnp.zeros(grid.num_cells, jnp.int32),
      door=jnp.full(grid.num_edges, door),
      furn_class=jnp.full(n_slots, -1, jnp.int32),
      furn_pos=jnp.zeros((n_slots, 2)),
      furn_half=jnp.zeros((n_slots, 2)),
      target_class=jnp.full(t, -1, jnp.int32),
      target_furn=jnp.zeros(t, jnp.int32),
      target_pos=jnp.zeros((t, 2)),
      spawn=jnp.zeros(3),
      spawn_cell=jnp.zeros((), jnp.int32),
      node_mask=None,
      node_adj=None,
      node_dist=None,
    )
    geoms = jax.tree_util.tree_map(np.asarray, place(spec, house))
    wall = geoms.cls == WALL_CLASS
    gap = _box_gap(xy, geoms.pos[wall, :2], geoms.size[wall, :2])
    free = gap.min(1) >= spec.robot["radius"] - spacing / np.sqrt(2)  # near where the robot's centre can be
    worst = max(worst, int(((gap < reach).sum(1) + furniture)[free].max()))
  return worst


def check_contact_proxies(spec: SceneSpec) -> None:
  """Raises SpecError unless `physics.contact_proxies` can carry every contact one env step can make."""
  need, have = contact_bound(spec), spec.physics["contact_proxies"]
  if have < need:
    raise SpecError(
      f"physics.contact_proxies: {have} cannot carry every contact: in this house geometry up to "
      f"{need} walls and furniture pieces lie within the robot's reach of one env step "
      f"({contact_reach(spec):.2f} m); set it to at least {need}"
    )


def with_contact_proxies(spec: SceneSpec, physics: mjx.Model, geoms: Geoms, xy: jax.Array) -> mjx.Model:
  """The physics model with its proxy boxes copied from the walls and furniture nearest to the robot at `xy`.

  MJX on CPU runs narrowphase and the solver on every possible pair, and contacts dominate its step
  (profiled: 10x slower than contact-free with 72 obstacles). A handful of proxies, re-aimed once per env
  step, carry every contact the step can make as long as no more than `contact_proxies` obstacles lie
  within `contact_reach` of the robot: `make_world` refuses a spec where `contact_bound` exceeds them.
  """
  k = spec.physics["contact_proxies"]
  solid = jnp.asarray(solid_mask(spec)) & (geoms.pos[:, 2] > 0)  # parked slots never collide
  # Squared footprint gaps, one (G,) array per axis: half the cost of a norm over a trailing axis of 2 on CPU.
  dx = jnp.maximum(jnp.abs(xy[0] - geoms.pos[:, 0]) - geoms.size[:, 0], 0.0)
  dy = jnp.maximum(jnp.abs(xy[1] - geoms.pos[:, 1]) - geoms.size[:, 1], 0.0)
  _, nearest = jax.lax.top_k(-jnp.where(solid, dx * dx + dy * dy, jnp.inf), k)
  size = geoms.size[nearest]
  return physics.replace(
    geom_pos=physics.geom_pos.at[:k].set(geoms.pos[nearest]),
    geom_size=physics.geom_size.at[:k].set(size),
    geom_rbound=physics.geom_rbound.at[:k].set(jnp.linalg.norm(size, axis=-1)),
  )


def drive(world: World, geoms: Geoms, data: mjx.Data, goal: jax.Array) -> mjx.Data:
  """Runs `substeps` physics steps among one layout's obstacles, re-evaluating the go-to-pose controller at each."""
  model = with_contact_proxies(world.spec, world.physics, geoms, data.qpos[:2])

  def substep(_, d):
    return mjx.step(model, d.replace(ctrl=velocity_command(d.qpos, goal, world.spec.robot)))

  with analytic_sphere_box():  # the robot against its box proxies: C's closest-point form (bench collider: 1.18-1.23x)
    return jax.lax.fori_loop(0, world.spec.physics["substeps"], substep, data)


# ----------------------------------------------------------------------------------------- sensing
def ray_directions(spec: SceneSpec, yaw) -> jax.Array:
  """(R, 3) unit vectors, left (+fov/2) to right (-fov/2) of the heading."""
  half = jnp.deg2rad(spec.sensor["fov_deg"]) / 2
  angles = yaw + jnp.linspace(half, -half, spec.sensor["rays"])
  return jnp.stack([jnp.cos(angles), jnp.sin(angles), jnp.zeros_like(angles)], -1)


def ray_scan(spec: SceneSpec, geoms: Geoms, pose: jax.Array):
  """Egocentric semantic scan from pose (x, y, yaw): (R,) depth in metres (max_range if nothing) and (R,) class ids.

  A planar caster: the rays are level and every obstacle is an axis-aligned box standing on the floor, so a ray
  meets the boxes whose height spans the sensor's at the entry of a 2-D slab test. It computes what `mj_multiRay`
  computes on the exported scene (tests/test_world.py) at a fraction of mjx.ray's cost, which tests every ray
  against every geom in 3-D.
  """
  s = spec.sensor
  d = ray_directions(spec, pose[2])
  # Per-axis arrays, not a trailing axis of 2: XLA's CPU loops over (R, G) planes are ~10x faster than (R, G, 2).
  inv_x = 1.0 / jnp.where(jnp.abs(d[:, 0]) < 1e-9, 1e-9, d[:, 0])[:, None]  # (R, 1); a ray along an axis
  inv_y = 1.0 / jnp.where(jnp.abs(d[:, 1]) < 1e-9, 1e-9, d[:, 1])[:, None]  # never leaves that slab
  seen = jnp.abs(s["height"] - geoms.pos[:, 2]) <= geoms.size[:, 2]  # (G,) parked slots lie below the floor
  cx, cy = geoms.pos[:, 0] - pose[0], geoms.pos[:, 1] - pose[1]  # (G,) box centres from the robot
  hx, hy = geoms.size[:, 0], geoms.size[:, 1]
  ax, bx = (cx - hx) * inv_x, (cx + hx) * inv_x  # (R, G) slab crossings
  ay, by = (cy - hy) * inv_y, (cy + hy) * inv_y
  near = jnp.maximum(jnp.minimum(ax, bx), jnp.minimum(ay, by))
  far = jnp.minimum(jnp.maximum(ax, bx), jnp.maximum(ay, by))
  # The entry face; from inside a box (the robot may stand on a target object) its exit face, as mj_multiRay.
  dist = jnp.where(seen & (near <= far) & (far >= 0), jnp.where(near >= 0, near, far), jnp.inf)  # (R, G)
  depth = dist.min(1)
  hit = depth <= s["max_range"]
  # Exact ties between classes (never in generated houses: pieces stand 5 cm off walls, targets 3 cm off
  # furniture) go to the higher class id, where C keeps the lower geom id. No argmin + gather: slower on CPU.
  cls = jnp.where(dist == depth[:, None], geoms.cls, 0).max(1)
  return jnp.where(hit, depth, s["max_range"]), jnp.where(hit, cls, 0)


def view_classes(cls: jax.Array, num_classes: int) -> jax.Array:
  """(3, num_classes) bool: classes seen in the left, front and right thirds of the scan (MGRL's views)."""
  n = cls.shape[-1]
  sector = (jnp.arange(n) * 3) // n  # 0 left, 1 front, 2 right
  seen = jax.nn.one_hot(cls, num_classes, dtype=bool) & (cls > 0)[:, None]  # (R, classes)
  return jnp.stack([(seen & (sector == k)[:, None]).any(0) for k in range(3)])


def room_bits(spec: SceneSpec, layout: Layout, xy: jax.Array) -> jax.Array:
  """(K,) bool, BRM's semantic signal: the type of the room the robot stands in."""
  rows, cols = spec.grid
  col = jnp.clip(jnp.floor(xy[0] / spec.cell_size), 0, cols - 1).astype(jnp.int32)
  row = jnp.clip(jnp.floor(xy[1] / spec.cell_size), 0, rows - 1).astype(jnp.int32)
  kind = layout.room_type[row * cols + col]
  return (jnp.arange(spec.num_rooms) == kind) & (kind >= 0)
