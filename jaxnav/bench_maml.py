"""MAML benchmarks: the sinusoid regression check, and meta-update time vmapped vs a Python loop over tasks."""
import time

import jax
import numpy as np


def bench_sinusoid(args) -> dict:
  """Finn et al.'s 10-shot sinusoid: MSE after one step for MAML (second and first order) and the pre-trained MLP."""
  from jaxnav import sinusoid

  cfg = sinusoid.SinusoidConfig(iterations=args.iterations, eval_tasks=args.eval_tasks)
  k_train, k_val, k_test = jax.random.split(jax.random.key(args.seed), 3)
  result = {"benchmark": "maml-sinusoid", "shots": cfg.shots, "inner_steps": 1, "inner_lr": cfg.inner_lr,
            "meta_batch": cfg.meta_batch, "iterations": cfg.iterations, "eval_tasks": cfg.eval_tasks,
            "eval_points": cfg.eval_points}
  evaluate = jax.jit(sinusoid.evaluate, static_argnums=(2, 3))
  for name, method, first_order in (("maml", "maml", False), ("fomaml", "maml", True),
                                    ("pretrained", "pretrained", False)):
    t = time.perf_counter()
    train = jax.jit(sinusoid.make_train(cfg, method, first_order)).lower(k_train).compile()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    params, _ = jax.block_until_ready(train(k_train))
    train_s = time.perf_counter() - t
    lr = cfg.inner_lr
    if method == "pretrained":  # its fine-tuning step size, tuned on validation tasks (as Finn et al.)
      lr = min(cfg.finetune_lrs, key=lambda a: float(evaluate(params, k_val, cfg, a).mean()))
    mse = np.asarray(evaluate(params, k_test, cfg, lr))
    result.update({f"{name}_mse": round(float(mse.mean()), 3),
                   f"{name}_mse_ci95": round(float(1.96 * mse.std() / np.sqrt(mse.size)), 3),
                   f"{name}_train_s": round(train_s, 2), f"{name}_compile_s": round(compile_s, 2)})
    if method == "pretrained":
      result["pretrained_finetune_lr"] = lr
    print(f"[{name}] {cfg.iterations} iterations in {train_s:.1f} s (+{compile_s:.1f} s compile): "
          f"MSE after one step {mse.mean():.3f}", flush=True)
  result["published_maml_mse"] = "0.77 ± 0.11 (Li et al. 2017, Table 1)"
  result["pretrained_over_maml"] = round(result["pretrained_mse"] / result["maml_mse"], 2)
  return result
