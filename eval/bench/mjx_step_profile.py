"""Where one `mjx.step` goes for B robots among their contact proxies (1 XLA device): ms per substep of each prefix
of its stages, timed as 20 substeps in one program with every output fed back into qpos (so nothing is hoisted out
of the loop; a stage's jit call alone costs ~2 ms of Python for its pytrees). Run: python eval/bench/mjx_step_profile.py
[B] [general]  (general: mujoco-mjx's sphere_convex instead of jaxnav's analytic collider). Output: mjx_step_profile.txt
"""

import contextlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import world
from jaxnav.collision import analytic_sphere_box
from jaxnav.envs.objnav import ObjectNav
from jaxnav.mjx import mjx

S, F = mjx._src.smooth, mjx._src.forward
STAGES = [
  ("kinematics", S.kinematics),
  ("com_pos", S.com_pos),
  ("crb", S.crb),
  ("factor_m", S.factor_m),
  ("collision", mjx._src.collision_driver.collision),
  ("make_constraint", mjx._src.constraint.make_constraint),
  ("transmission", S.transmission),
  ("fwd_velocity", F.fwd_velocity),
  ("fwd_actuation", F.fwd_actuation),
  ("fwd_acceleration", F.fwd_acceleration),
  ("solve", mjx._src.solver.solve),
  ("euler", F.euler),
]
N, REPS = 20, 5


def main():
  b = int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1].isdigit() else 512
  collider = contextlib.nullcontext if "general" in sys.argv else analytic_sphere_box
  env = ObjectNav()
  params = jax.jit(jax.vmap(env.sample_params))(jax.random.split(jax.random.key(0), b))
  _, state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(1), b), params)
  step = jax.jit(jax.vmap(env.step))
  rng = np.random.default_rng(0)
  for t in range(30):  # robots spread over their houses, some against walls
    a = jnp.asarray(np.where(rng.random(b) < 0.7, 0, rng.integers(0, 3, b)))
    _, state, *_ = step(jax.random.split(jax.random.key(t), b), state, a, params)
  data = state.data.replace(ctrl=jnp.tile(jnp.array([1.0, 0.5, 0.3]), (b, 1)))
  proxies = jax.vmap(lambda g, d: world.with_contact_proxies(env.spec, env.world.physics, g, d.qpos[:2]))
  model = jax.jit(proxies)(params.geoms, data)

  def leafsum(d):
    return sum(
      jnp.sum(x.astype(jnp.float32)) for x in jax.tree_util.tree_leaves(d) if jnp.issubdtype(x.dtype, jnp.floating)
    )

  def program(k):
    def one(m, d):
      for _, f in STAGES[:k]:
        d = f(m, d)
      return d

    def body(_, d):
      out = jax.vmap(one)(model, d)
      return out.replace(qpos=out.qpos + 1e-30 * leafsum(out))

    with collider():
      return jax.jit(lambda d: jax.lax.fori_loop(0, N, body, d)).lower(data).compile()

  def ms(fn):
    jax.block_until_ready(fn(data))
    best = np.inf
    for _ in range(3):
      t = time.perf_counter()
      for _ in range(REPS):
        out = fn(data)
      jax.block_until_ready(out)
      best = min(best, (time.perf_counter() - t) / REPS / N * 1e3)
    return best

  print(f"B = {b}, collider: {'general' if 'general' in sys.argv else 'analytic'}; ms per substep (best of 3)")
  prev = 0.0
  for k in range(len(STAGES) + 1):
    t = ms(program(k))
    print(f"+{STAGES[k - 1][0] if k else '(feedback only)':18s} {t:7.3f}  (+{t - prev:6.3f})", flush=True)
    prev = t
  with collider():
    whole = (
      jax.jit(lambda d: jax.lax.fori_loop(0, N, lambda _, d: jax.vmap(mjx.step)(model, d), d)).lower(data).compile()
    )
  print(f"{'whole mjx.step':19s} {ms(whole):7.3f}")


if __name__ == "__main__":
  main()
