"""The runs' shared figures: the on-policy trainer's learning curves (success, SPL and return of the training
episodes per seed) and text-MAML's adaptation and meta-training curves."""

import matplotlib.pyplot as plt
import numpy as np

from jaxnav.algos import text_maml


def _window(values: np.ndarray, weights: np.ndarray, window: int):
  """Episode-weighted moving averages of per-update rates (S, U): Σ rate·episodes / Σ episodes over the window."""
  window = max(1, min(window, values.shape[1]))
  kernel = np.ones(window)
  num = np.stack([np.convolve(v * w, kernel, mode="valid") for v, w in zip(values, weights)])
  den = np.stack([np.convolve(w, kernel, mode="valid") for w in weights])
  return num / np.maximum(den, 1), window


def curves_plot(
  curves: dict,
  steps_per_update: int,
  path,
  random: dict | None = None,
  xlabel: str = "env steps per seed",
  title: str = "actor-critic in the batched MJX houses (band: min–max over seeds)",
) -> None:
  """Success, SPL and return vs env steps (`xlabel`'s unit, `steps_per_update` an update) per seed, the mean over
  seeds and a min–max band; `random` ({field: value}) draws the random policy's training-split level."""
  fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
  for algo, c in curves.items():
    episodes = np.asarray(c["episodes"], float)
    for ax, name in zip(axes, ("success", "spl", "return")):
      values, window = _window(np.asarray(c[name], float), episodes, max(1, episodes.shape[1] // 50))
      steps = (np.arange(values.shape[1]) + window) * steps_per_update
      (line,) = ax.plot(steps, values.mean(0), label=f"{algo} (mean of {values.shape[0]} seeds)")
      if values.shape[0] > 1:
        ax.fill_between(steps, values.min(0), values.max(0), color=line.get_color(), alpha=0.2)
  for ax, name in zip(axes, ("success", "spl", "return")):
    if random and name in random:
      ax.axhline(random[name], color="gray", ls="--", label="random (seen_scenes)")
    ax.set_xlabel(xlabel)
    ax.set_title(f"training episodes' {name}")
    ax.grid(alpha=0.3)
  axes[0].legend(loc="upper left", fontsize=8)
  fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)


def maml_adaptation(results: dict, scenarios, path, title: str, field: str = "success", every: int = 1) -> None:
  """text-MAML Fig. 5: `field` during adaptation to new tasks per scenario and method (results {scenario:
  {method: {field: (seeds, tasks, P)}}}, scored every `every` updates), mean over seeds × tasks with the band of
  the seeds' means."""
  methods = [m for m in results[scenarios[0]] if m != "tasks"]
  fig, axes = plt.subplots(1, len(scenarios), figsize=(5 * len(scenarios), 4), sharey=True)
  for ax, scenario in zip(np.atleast_1d(axes), scenarios):
    for method in methods:
      per_seed = np.asarray(results[scenario][method][field], float).mean(1)  # (seeds, P)
      x = every * np.arange(per_seed.shape[-1])
      ax.plot(x, per_seed.mean(0), marker="o", label=method)
      ax.fill_between(x, per_seed.min(0), per_seed.max(0), alpha=0.2)
    ax.set_title(scenario)
    ax.set_xlabel("adaptation updates")
    ax.grid(alpha=0.3)
  np.atleast_1d(axes)[0].set_ylabel(field)
  np.atleast_1d(axes)[0].legend(loc="best")
  fig.suptitle(f"{title} (band: min–max over seeds)")
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)


def maml_training(curves: dict, path, plain: str) -> None:
  """Meta-training: the sampled episodes' success before and after the inner step, and the plain agent's (curves
  {"inner_success", "outer_success", "plain_success"} (seeds, N)), moving averages with the band over seeds."""
  fig, ax = plt.subplots(figsize=(7, 4.5))
  labels = dict(zip(text_maml.CURVES, ("MAML, before the inner step", "MAML, after it", plain)))
  for name, label in labels.items():
    curve = np.asarray(curves[name], float)
    window = max(1, curve.shape[1] // 20)
    smooth = np.stack([np.convolve(c, np.ones(window) / window, mode="valid") for c in curve])
    x = np.arange(smooth.shape[1]) + window
    ax.plot(x, smooth.mean(0), label=label)
    ax.fill_between(x, smooth.min(0), smooth.max(0), alpha=0.2)
  ax.set_xlabel("outer updates")
  ax.set_ylabel(f"success of the sampled episodes (moving average of {window})")
  ax.grid(alpha=0.3)
  ax.legend(loc="best")
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)
