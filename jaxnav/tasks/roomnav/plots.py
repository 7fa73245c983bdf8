"""The roomnav study's figures (BRM's Figs. 1–4) and its table."""

import matplotlib.pyplot as plt
import numpy as np

from jaxnav.render import draw_layout

COLORS = {"random": "#43a047", "pure_subpolicy": "#e53935", "brm": "#8e24aa", "lstm_controller": "#fb8c00"}


def _color(name):
  return COLORS.get(name.split("_N")[0], "#607d8b")


def success_plot(summary: dict, groups: list, horizons: list, labels: list, path, title: str) -> None:
  """Success by door bin from the spawn room to the target room with 95 % intervals, one panel per H and row per group
  of policies (BRM Figs. 2, 4): groups [(row label, [policy names])]."""
  x = np.arange(len(labels))
  fig, axes = plt.subplots(
    len(groups), len(horizons), figsize=(4.2 * len(horizons), 3.4 * len(groups)), squeeze=False, sharey=True
  )
  for r, (label, names) in enumerate(groups):
    for c, h in enumerate(horizons):
      ax = axes[r, c]
      for i, name in enumerate(names):
        rows = summary[name][f"H{h}"]["by_doors"]
        ys = np.array([np.nan if b["mean"] is None else b["mean"] for b in rows])
        err = np.array([0.0 if b["ci"] is None else b["ci"] for b in rows])
        shift = (i - (len(names) - 1) / 2) * 0.08  # side by side, so the intervals do not hide each other
        ax.errorbar(x + shift, ys, err, fmt="o-", capsize=3, color=_color(name), label=name)
      ax.set_xticks(x, labels, fontsize=8)
      ax.set_title(f"{label}, H = {h}", fontsize=10)
      ax.set_xlabel("from the spawn room to the target room")
      ax.set_ylim(-0.02, 1.02)
      ax.grid(alpha=0.3)
      if c == 0:
        ax.set_ylabel("success (95 % CI)")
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


def _pm(mean, ci, fmt=".3f", sign="") -> str:
  return "–" if mean is None else f"{mean:{sign}{fmt}}" + ("" if ci is None else f" ± {ci:{fmt}}")


def table(summary: dict, names: list, horizons: list, labels: list, bins: list, comparisons: dict, seeds: int) -> str:
  """table.md: success per policy and H (bins weighted by their share of houses), by door bin at every H, by metres
  at the longest H, and the paired comparisons overall and per door bin."""
  hs = [f"H{h}" for h in horizons]
  first = summary[names[0]][hs[0]]["by_doors"]
  count = ", ".join(f"{b['episodes'] // seeds} {label}" for b, label in zip(first, labels))
  lines = [
    f"# RoomNav: success on unseen houses ({seeds} seed(s); episodes per seed: {count})",
    "",
    (
      "± = 95 % Student-t half-width over the seeds' own means (a seed's overall: its door bins weighted by their "
      "share of houses)"
      if seeds > 1
      else "± = 95 % half-width over the episodes of the one seed (the spread between training seeds is not in it); "
      "overall = the door bins weighted by their share of houses"
    )
    + ".",
    "",
    "| policy | " + " | ".join(hs) + " | sub-tasks proposed |",
    "|---" * (len(hs) + 2) + "|",
  ]
  for name in names:
    row = summary[name]
    plans = f"{row['decisions']:.1f}" if name.startswith(("brm", "lstm")) else "–"  # the others propose nothing
    lines.append(
      f"| {name} | " + " | ".join(_pm(row[h]["success"], row[h]["success_ci"]) for h in hs) + f" | {plans} |"
    )
  for h in hs:
    lines += ["", f"## Success by doors from the spawn room to the target room, {h}", ""]
    lines += ["| policy | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
    for name in names:
      lines.append(
        f"| {name} | " + " | ".join(_pm(b["mean"], b["ci"], ".2f") for b in summary[name][h]["by_doors"]) + " |"
      )
  edges = [f"{a:g}–{b:g} m" for a, b in zip(bins, bins[1:])]
  lines += ["", f"## Success by metres from the spawn to the target room, {hs[-1]}", ""]
  lines += ["| policy | " + " | ".join(edges) + " |", "|---" * (len(edges) + 1) + "|"]
  for name in names:
    vals = summary[name]["by_distance"][hs[-1]]
    lines.append(f"| {name} | " + " | ".join("–" if v is None else f"{v:.2f}" for v in vals) + " |")
  lines.append("| episodes | " + " | ".join(str(n) for n in summary[names[0]]["bin_episodes"]) + " |")
  lines += ["", "## Paired differences in success (the same episodes and seeds)", ""]
  lines += ["| comparison | episodes | " + " | ".join(hs) + " |", "|---" * (len(hs) + 2) + "|"]
  cell = lambda r: "–" if r is None else f"{_pm(r['diff'], r['ci'], sign='+')} ({r['verdict']})"  # noqa: E731
  for label, by_h in comparisons.items():
    lines.append(f"| {label} | overall | " + " | ".join(cell(by_h[h]) for h in hs) + " |")
    for k, bin_label in enumerate(labels):
      lines.append(f"| {label} | {bin_label} | " + " | ".join(cell(by_h[h]["by_doors"][k]) for h in hs) + " |")
  return "\n".join(lines) + "\n"
