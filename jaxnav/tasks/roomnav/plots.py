"""The roomnav study's figures (BRM's Figs. 1–4) and its table."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jaxnav.render import draw_layout

COLORS = {"random": "#43a047", "pure_subpolicy": "#e53935", "brm": "#8e24aa", "lstm_controller": "#fb8c00"}


def _color(name):
  return COLORS.get(name.split("_N")[0], "#607d8b")


def success_plot(summary: dict, groups: list, horizons: list, bins: list, path, title: str) -> None:
  """Success vs metres from the spawn to the target room, one panel per H and row per group of policies (BRM Figs. 2,
  4): groups [(row label, [policy names])]."""
  centres = [(a + b) / 2 for a, b in zip(bins, bins[1:])]
  fig, axes = plt.subplots(
    len(groups), len(horizons), figsize=(4.2 * len(horizons), 3.4 * len(groups)), squeeze=False, sharey=True
  )
  for r, (label, names) in enumerate(groups):
    for c, h in enumerate(horizons):
      ax = axes[r, c]
      for name in names:
        ys = summary[name]["by_distance"][f"H{h}"]
        ax.plot(centres, [np.nan if y is None else y for y in ys], "o-", color=_color(name), label=name)
      ax.set_title(f"{label}, H = {h}", fontsize=10)
      ax.set_xlabel("metres from spawn to target room")
      ax.set_ylim(-0.02, 1.02)
      ax.grid(alpha=0.3)
      if c == 0:
        ax.set_ylabel("success")
        ax.legend(fontsize=7)
  fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(path, dpi=80)
  plt.close(fig)


def prior_plot(spec, rooms: np.ndarray, rho: float, path) -> None:
  """BRM Fig. 1 for every room type: the learned P(z) of each other type beside the spec's hidden affinity (scaled
  to the learned maximum), sorted most to least likely."""
  K = spec.num_rooms
  cols = 4
  rows = -(-K // cols)
  fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
  hidden = spec.room_affinity
  for i, ax in enumerate(axes.ravel()):
    if i >= K:
      ax.axis("off")
      continue
    others = sorted((j for j in range(K) if j != i), key=lambda j: -rooms[i, j])
    x = np.arange(len(others))
    ax.bar(x - 0.2, rooms[i, others], 0.4, color="#8e24aa", label="learned P(connected)")
    scale = rooms[i, others].max() / max(hidden[i, others].max(), 1e-9)
    ax.bar(x + 0.2, hidden[i, others] * scale, 0.4, color="#9e9e9e", label="hidden affinity (scaled)")
    ax.set_xticks(x, [spec.room_names[j].replace("_", "\n") for j in others], fontsize=6)
    ax.set_title(spec.room_names[i], fontsize=10)
    if i == 0:
      ax.legend(fontsize=6)
  fig.suptitle(f"BRM's learned prior vs the spec's hidden room-connectivity prior (Spearman ρ = {rho:.2f} over pairs)")
  fig.tight_layout()
  fig.savefig(path, dpi=80)
  plt.close(fig)


def trajectory_plot(
  spec, task, poses: np.ndarray, subs: np.ndarray, log_post: np.ndarray, log_prior: np.ndarray, title: str, path
) -> None:
  """BRM Fig. 3: one guided episode on the map, coloured by the sub-target in force, beside the posterior graph
  at its end (edge width: P(connected); red: raised above the prior, grey: lowered)."""
  fig, (ax, gx) = plt.subplots(1, 2, figsize=(14, 6.5))
  draw_layout(spec, task.layout, task.geoms, ax)
  start = np.asarray(task.layout.spawn[:2])
  xy = np.concatenate([start[None], poses])
  for k in np.unique(subs):
    seg = np.where(np.concatenate([[subs[0] == k], subs == k]), 0, 1)
    pts = np.where(seg[:, None] == 0, xy, np.nan)
    ax.plot(*pts.T, lw=2.2, zorder=9, label=f"sub-target {spec.room_names[k]}")
  ax.legend(loc="upper right", fontsize=7)
  K = spec.num_rooms
  angle = 2 * np.pi * np.arange(K) / K
  pos = np.stack([np.cos(angle), np.sin(angle)], 1)
  post, before = np.exp(log_post), np.exp(log_prior)
  for i in range(K):
    for j in range(i + 1, K):
      change = post[i, j] - before[i, j]
      color = "#d32f2f" if change > 0.01 else "#9e9e9e" if change < -0.01 else "#90caf9"
      gx.plot(*pos[[i, j]].T, color=color, lw=0.3 + 4 * post[i, j], alpha=0.9 if abs(change) > 0.01 else 0.5, zorder=1)
  target = int(task.target)
  gx.scatter(
    *pos.T,
    s=500,
    color=[spec.room_colors[k] for k in range(K)],
    edgecolors=["k" if k != target else "#d32f2f" for k in range(K)],
    linewidths=[1 if k != target else 3 for k in range(K)],
    zorder=2,
  )
  for (x, y), name in zip(pos, spec.room_names):
    gx.text(x * 1.22, y * 1.22, name, ha="center", va="center", fontsize=9)
  gx.set_xlim(-1.6, 1.6)
  gx.set_ylim(-1.6, 1.6)
  gx.set_aspect("equal")
  gx.axis("off")
  gx.set_title("posterior at the end (width: P(connected); red: raised, grey: lowered, blue: unobserved)", fontsize=9)
  fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(path, dpi=80)
  plt.close(fig)


def table(summary: dict, names: list, horizons: list, bins: list, comparisons: dict, seeds: int, episodes: int) -> str:
  """table.md: success per policy and H, success by distance at the longest H, and the paired comparisons."""
  hs = [f"H{h}" for h in horizons]
  lines = [
    f"# RoomNav: success on unseen houses ({seeds} seed(s) x {episodes} episodes; ± = 95 % half-width)",
    "",
    "| policy | " + " | ".join(hs) + " | sub-tasks proposed |",
    "|---" * (len(hs) + 2) + "|",
  ]
  for name in names:
    row = summary[name]
    cell = lambda h: f"{row[h]['success']:.3f}" + (
      f" ± {row[h]['success_ci']:.3f}" if row[h]["success_ci"] is not None else ""
    )  # noqa: E731
    plans = f"{row['decisions']:.1f}" if name.startswith(("brm", "lstm")) else "–"  # the others propose nothing
    lines.append(f"| {name} | " + " | ".join(cell(h) for h in hs) + f" | {plans} |")
  edges = [f"{a:g}–{b:g} m" for a, b in zip(bins, bins[1:])]
  for h in hs:
    lines += [
      "",
      f"## Success by metres from spawn to target room, {h}",
      "",
      "| policy | " + " | ".join(edges) + " |",
      "|---" * (len(edges) + 1) + "|",
    ]
    for name in names:
      vals = summary[name]["by_distance"][h]
      lines.append(f"| {name} | " + " | ".join("–" if v is None else f"{v:.2f}" for v in vals) + " |")
    lines.append("| episodes | " + " | ".join(str(n) for n in summary[names[0]]["bin_episodes"]) + " |")
  lines += [
    "",
    "## Paired differences in success (same episodes and seeds)",
    "",
    "| comparison | " + " | ".join(hs) + " |",
    "|---" * (len(hs) + 1) + "|",
  ]
  for label, by_h in comparisons.items():
    lines.append(
      f"| {label} | "
      + " | ".join(
        f"{by_h[h]['diff']:+.3f}"
        + (f" ± {by_h[h]['ci']:.3f}" if by_h[h]["ci"] is not None else "")
        + f" ({by_h[h]['verdict']})"
        for h in hs
      )
      + " |"
    )
  return "\n".join(lines) + "\n"
