"""Finn et al.'s sinusoid regression (Finn et al. 2017, §5.1), the standard check of a MAML implementation.

A task is y = A sin(x − φ), A ~ U[0.1, 5], φ ~ U[0, π], x ~ U[−5, 5]; the model a 1-40-40-1 ReLU MLP that sees
K points of a new task and takes one SGD step (α = 0.01). MAML meta-trains for that step; the baseline is the same
MLP pre-trained on all tasks at once, fine-tuned with the best of several step sizes (chosen on other tasks).
"""

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import nn, optim
from jaxnav.algos import maml

NET = nn.mlp((40, 40, 1))


@dataclasses.dataclass(frozen=True)
class SinusoidConfig:
  iterations: int = 70000  # outer steps, for MAML and for pre-training alike (as Finn et al.)
  meta_batch: int = 25  # tasks per outer step
  shots: int = 10  # K points a task shows for adaptation (and K more for MAML's outer loss)
  inner_lr: float = 0.01  # α, one SGD step
  outer_lr: float = 1e-3  # Adam β
  eval_tasks: int = 600
  eval_points: int = 100  # query points per evaluation task
  finetune_lrs: tuple = (0.001, 0.003, 0.01, 0.03, 0.1)  # the baseline's step sizes to choose from


def sample_tasks(key, n: int):
  """(n,) amplitudes and phases."""
  k_amp, k_phase = jax.random.split(key)
  return jax.random.uniform(k_amp, (n,), minval=0.1, maxval=5.0), jax.random.uniform(k_phase, (n,), maxval=jnp.pi)


def sample_points(key, amplitude, phase, k: int):
  """(x (k, 1), y (k, 1)) of one task."""
  x = jax.random.uniform(key, (k, 1), minval=-5.0, maxval=5.0)
  return x, amplitude * jnp.sin(x - phase)


def mse(params, batch):
  x, y = batch
  return jnp.mean((NET.apply(params, x) - y) ** 2), {}


def _task_batches(key, cfg: SinusoidConfig, n: int):
  """(train (n, 1, K, 1) pairs — one inner step — and val (n, K, 1) pairs) of n fresh tasks."""
  k_task, k_train, k_val = jax.random.split(key, 3)
  amp, phase = sample_tasks(k_task, n)
  points = jax.vmap(sample_points, (0, 0, 0, None))
  train = points(jax.random.split(k_train, n), amp, phase, cfg.shots)
  val = points(jax.random.split(k_val, n), amp, phase, cfg.shots)
  return jax.tree_util.tree_map(lambda x: x[:, None], train), val


def make_train(cfg: SinusoidConfig, method: str, first_order: bool = False):
  """train(key) -> (params, (iterations,) loss curve); method "maml" or "pretrained" (joint regression)."""
  opt = optim.adam(cfg.outer_lr)
  if method == "maml":
    update = maml.make_meta_update(mse, opt, first_order=first_order)
  elif method != "pretrained":
    raise ValueError(f"method must be maml or pretrained, got {method!r}")

  def step(carry, key):
    params, state = carry
    train, val = _task_batches(key, cfg, cfg.meta_batch)
    if method == "maml":
      meta, state, metrics = update({"params": params, "lr": jnp.float32(cfg.inner_lr)}, state, train, val)
      return (meta["params"], state), metrics["outer"]["loss"].mean()
    batch = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[:, 0], b], 1), train, val)  # same points
    value, grads = jax.value_and_grad(lambda p: jax.vmap(lambda b: mse(p, b)[0])(batch).mean())(params)
    params, state = opt.update(grads, state, params)
    return (params, state), value

  def train(key):
    k_init, k_steps = jax.random.split(key)
    params = NET.init(k_init, 1)
    state = opt.init({"params": params, "lr": jnp.float32(cfg.inner_lr)} if method == "maml" else params)
    (params, _), curve = jax.lax.scan(step, (params, state), jax.random.split(k_steps, cfg.iterations))
    return params, curve

  return train


def evaluate(params, key, cfg: SinusoidConfig, lr: float, steps: int = 1) -> jax.Array:
  """(eval_tasks,) MSE on eval_points query points after `steps` SGD steps of size lr on K shots of each task."""
  k_task, k_shots, k_query = jax.random.split(key, 3)
  amp, phase = sample_tasks(k_task, cfg.eval_tasks)

  def one(ks, kq, a, p):
    shots = sample_points(ks, a, p, cfg.shots)
    batches = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (steps,) + x.shape), shots)
    adapted, _ = maml.adapt(mse, params, lr, batches)
    return mse(adapted, sample_points(kq, a, p, cfg.eval_points))[0]

  return jax.vmap(one)(jax.random.split(k_shots, cfg.eval_tasks), jax.random.split(k_query, cfg.eval_tasks), amp, phase)


def run(args) -> dict:
  """Finn et al.'s 10-shot sinusoid: MSE after one step for MAML (second and first order) and the pre-trained MLP."""
  cfg = SinusoidConfig(iterations=args.iterations, eval_tasks=args.eval_tasks)
  k_train, k_val, k_test = jax.random.split(jax.random.key(args.seed), 3)
  result = {
    "benchmark": "maml-sinusoid",
    "shots": cfg.shots,
    "inner_steps": 1,
    "inner_lr": cfg.inner_lr,
    "meta_batch": cfg.meta_batch,
    "iterations": cfg.iterations,
    "eval_tasks": cfg.eval_tasks,
    "eval_points": cfg.eval_points,
  }
  score = jax.jit(evaluate, static_argnums=(2, 3))
  for name, method, first_order in (
    ("maml", "maml", False),
    ("fomaml", "maml", True),
    ("pretrained", "pretrained", False),
  ):
    t = time.perf_counter()
    train = jax.jit(make_train(cfg, method, first_order)).lower(k_train).compile()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    params, _ = jax.block_until_ready(train(k_train))
    train_s = time.perf_counter() - t
    lr = cfg.inner_lr
    if method == "pretrained":  # its fine-tuning step size, tuned on validation tasks (as Finn et al.)
      lr = min(cfg.finetune_lrs, key=lambda a: float(score(params, k_val, cfg, a).mean()))
    mse = np.asarray(score(params, k_test, cfg, lr))
    result.update(
      {
        f"{name}_mse": round(float(mse.mean()), 3),
        f"{name}_mse_ci95": round(float(1.96 * mse.std() / np.sqrt(mse.size)), 3),
        f"{name}_train_s": round(train_s, 2),
        f"{name}_compile_s": round(compile_s, 2),
      }
    )
    if method == "pretrained":
      result["pretrained_finetune_lr"] = lr
    print(
      f"[{name}] {cfg.iterations} iterations in {train_s:.1f} s (+{compile_s:.1f} s compile): "
      f"MSE after one step {mse.mean():.3f}",
      flush=True,
    )
  result["published_maml_mse"] = "0.77 ± 0.11 (Li et al. 2017, Table 1)"
  result["pretrained_over_maml"] = round(result["pretrained_mse"] / result["maml_mse"], 2)
  return result
