"""Learning curves of the on-policy trainer's runs: success, SPL and return of the training episodes per seed."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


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
