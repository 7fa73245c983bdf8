"""Figures and tables of a run: learning curves with percentile bands, results beside the paper's."""

import matplotlib.pyplot as plt
import numpy as np

from jaxnav.tasks.keys.config import KeysConfig


def _smoothed(values: np.ndarray, cfg: KeysConfig, window: int = 25):
  """(episodes (U',), per-agent moving averages (A, U')) of per-update values (A, U): a handful of episodes per
  update make raw per-agent curves too noisy for a percentile band."""
  window = max(1, min(window, values.shape[1]))
  kernel = np.ones(window) / window
  smooth = np.stack([np.convolve(v, kernel, mode="valid") for v in values])
  episodes = (np.arange(smooth.shape[1]) + window) * cfg.episodes_per_update
  return episodes, smooth


def keys_curves(curves: dict, cfg: KeysConfig, path) -> None:
  """The keys paper Fig. 4: reward, success and steps per update, mean over agents with the 5–95 % band."""
  fig, axes = plt.subplots(1, 3, figsize=(14, 4))
  for ax, name in zip(axes, ("reward", "success", "steps")):
    episodes, values = _smoothed(np.asarray(curves[name], float), cfg)
    lo, hi = np.percentile(values, [5, 95], axis=0)
    ax.fill_between(episodes, lo, hi, alpha=0.25, label="5–95 % of agents")
    ax.plot(episodes, values.mean(0), label=f"mean of {values.shape[0]} agents")
    ax.set_xlabel("training episodes per agent")
    ax.set_title(f"{name} (moving average of 25 updates)")
    ax.grid(alpha=0.3)
  axes[1].legend(loc="lower right")
  fig.suptitle(f"keys task: {cfg.models} placement models x {cfg.inits} initialisations, REINFORCE")
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)


def pretraining_curves(curves: dict, cfg: KeysConfig, path) -> None:
  """The keys paper's "faster convergence": mean success per update with and without proxy-task pre-training."""
  fig, ax = plt.subplots(figsize=(7, 4.5))
  for name, c in curves.items():
    episodes, values = _smoothed(np.asarray(c["success"], float), cfg)
    lo, hi = np.percentile(values, [5, 95], axis=0)
    ax.fill_between(episodes, lo, hi, alpha=0.2)
    ax.plot(episodes, values.mean(0), label=name.replace("_", " "))
  for level in (0.8, 0.9):
    ax.axhline(level, color="grey", lw=0.7, ls="--")
  ax.set_xlabel("training episodes per agent")
  ax.set_ylabel("success (moving average of 25 updates)")
  ax.set_ylim(0, 1)
  ax.grid(alpha=0.3)
  ax.legend(loc="lower right")
  ax.set_title("keys task: learning with and without proxy-task pre-training (5–95 % band)")
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)


def keys_table(summary: dict, paper: dict) -> str:
  """Markdown: success and steps per split and policy, ours beside the keys paper's Tables 1, 2 and II."""
  lines = [
    "| split | policy | success (ours) | success (paper) | steps (ours) | steps (paper) |",
    "|---|---|---|---|---|---|",
  ]
  for split in ("train_envs", "unseen_envs", "unseen_targets"):
    for policy, ours in summary[split].items():
      ref = paper.get((split, policy))
      steps = "–" if ours["steps_mean"] is None else f"{ours['steps_mean']:.2f} ± {ours['steps_std']:.2f}"
      lines.append(
        f"| {split} | {policy} | {ours['success_mean']:.2f} ± {ours['success_std']:.2f} | "
        f"{f'{ref[0]:.2f} ± {ref[1]:.2f}' if ref else '–'} | {steps} | "
        f"{f'{ref[2]:.2f} ± {ref[3]:.2f}' if ref else '–'} |"
      )
  embodied = summary.get("embodied")
  if embodied:
    lines += [
      "",
      "Embodied check (MJX robot driving each picked pose along the roadmap; unseen houses, trained targets):",
      "",
      "| policy | graph success | embodied success | SPL | path (m, successful) | optimal (m) |",
      "|---|---|---|---|---|---|",
    ]
    for policy, m in embodied.items():
      path = "–" if m["path_m_mean"] is None else f"{m['path_m_mean']:.1f}"
      lines.append(
        f"| {policy} | {m['graph_success_mean']:.2f} | {m['success_mean']:.2f} | "
        f"{m['spl_mean']:.2f} ± {m['spl_std']:.2f} | {path} | {m['optimal_m_mean']:.1f} |"
      )
  analytic = summary.get("random_analytic")
  if analytic:
    lines.append("")
    lines.append(
      "Random policy, analytic expectation 1 − C(n−g, 10)/C(n, 10) over the evaluation houses: "
      + ", ".join(f"{split} {p:.3f}" for split, p in analytic.items())
    )
  return "\n".join(lines) + "\n"


def keys_classwise(classwise: dict, path) -> None:
  """The keys paper Fig. 6: success per target class and policy — trained classes, then the held-out ones."""
  groups = [(split, classwise[split]) for split in ("unseen_envs", "unseen_targets") if split in classwise]
  policies = list(groups[0][1])
  classes = [(split, c) for split, per in groups for c in per[policies[0]]]
  x = np.arange(len(classes))
  width = 0.8 / len(policies)
  fig, ax = plt.subplots(figsize=(max(8, 0.55 * len(classes)), 4.5))
  for i, policy in enumerate(policies):
    ax.bar(
      x + (i - (len(policies) - 1) / 2) * width,
      [dict(groups)[s][policy].get(c, np.nan) for s, c in classes],
      width,
      label=policy.replace("_", " "),
    )
  ax.set_xticks(x, [c + (" *" if s == "unseen_targets" else "") for s, c in classes], rotation=60, ha="right")
  ax.set_ylabel("success within 10 picks")
  ax.set_ylim(0, 1.05)
  ax.grid(axis="y", alpha=0.3)
  ax.legend(loc="lower left", ncols=len(policies), fontsize=8)
  ax.set_title("keys task, unseen houses: success per target class (* never trained on)")
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)
