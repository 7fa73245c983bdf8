"""The papers' orderings of graph-prior agents tested on jaxnav's houses: paired differences over the same episodes
and seeds, their 95 % intervals and a verdict in words; the tables in distil-adapt's and MGRL's layouts."""

import numpy as np

from jaxnav.splits import SPLITS
from jaxnav.stats import paired, seeds_needed, verdict
from jaxnav.tasks.objnav.trainer import run_name

FROZEN = "_frozen"  # an adapting run played from its meta-trained θ₀ with its inner steps off

# (paper, better, worse, the split the paper makes the claim on, what the paper reports): pre-registered, each
# claim's primary test is greedy success on that split, paired over the same episodes and seeds (Student t over the
# seeds' mean differences, 95 %); the other splits are reported beside it. distil-adapt's numbers survive for
# Table 1 only (its Tables 2 and 4 lost theirs in the text copy); its "A3C" row has no numbers, the ordering is its
# text's. Its tables are on unseen scenes (AI2-THOR's test rooms); MGRL's Table 3 claims full > graph-only on seen
# scenes and reports the reverse on new ones (its own reversal, a claim of its own here).
CLAIMS = [
  (
    "distil-adapt",
    "gtn_critic",
    "gcn_input",
    "unseen_scenes",
    "text: the GTN critic above the scene-prior GCN (Table 1's 43.8 vs 35.13 is the full method, which adapts)",
  ),
  ("distil-adapt", "gcn_input", "a2c", "unseen_scenes", "Table 1 / text: the scene-prior GCN above plain A3C"),
  ("distil-adapt", "gtn_critic", "gtn_input", "unseen_scenes", "Table 2: the graph in the critic above as input"),
  ("distil-adapt", "gtn_input", "gtn_policy", "unseen_scenes", "Table 2 / text: input above the policy"),
  ("MGRL", "mgrl", "a2c", "unseen_scenes", "Table 1, test 3 (new scenes of all types): 61.22 vs 58.89 success"),
  ("MGRL", "mgrl", "mgrl_graph_only", "seen_scenes", "Table 3: 73.2 vs 71.0 on seen scenes"),
  ("MGRL", "mgrl_graph_only", "mgrl", "unseen_scenes", "Table 3's reversal: 63.12 vs 60.12 on new scenes"),
  ("MGRL", "mgrl", "gcn_input", "unseen_scenes", "Table 2: 60.12 vs Yang et al.'s 56.9 (new scenes)"),
  ("MGRL", "a2c", "random", "unseen_scenes", "Table 1: 59.9 / 58.8 / 58.89 vs 50.4 / 36.4 / 55.67"),
  ("MGRL", "mgrl_graph_only", "random", "unseen_scenes", "Tables 1 and 3: graph-only 71.0 / 63.12 vs random"),
  ("distil-adapt", "gtn_critic_savn", "savn", "unseen_scenes", "Table 1: 43.8 vs 40.86 success, 17.27 vs 16.15 SPL"),
  ("distil-adapt", "savn", "gcn_input", "unseen_scenes", "Table 1: 40.86 vs 35.13 success, 16.15 vs 15.47 SPL"),
  (
    "distil-adapt",
    "gtn_critic_savn",
    "gtn_critic",
    "unseen_scenes",
    "text: the test-time gradients add to the graph critic, most on L≥5 (33.68 vs SAVN's 28.70)",
  ),
  ("SAVN", "savn", "a2c", "unseen_scenes", "SAVN Table 1 / distil-adapt text: adapting above the same network"),
  # the adaptation's own effect: one meta-trained θ₀ and φ played over the same episodes with its inner steps and
  # with them switched off (FROZEN), so the spread between training seeds cancels in each seed's difference
  ("SAVN", "savn", "savn" + FROZEN, "unseen_scenes", "SAVN §4: the inner steps themselves improve navigation"),
  (
    "distil-adapt",
    "gtn_critic_savn",
    "gtn_critic_savn" + FROZEN,
    "unseen_scenes",
    "text: the test-time gradients help the full method (the same θ₀, inner steps on against off)",
  ),
]
HALF_WIDTH_GOAL = 0.06  # a primary claim's pre-registered 95 % half-width (points of success): wider is underpowered
ADAPTATION_GOAL = 0.05  # the same for the adaptation's own effect (within one meta-trained θ₀)
# The primary measure's policy: actions sampled from π, as SAVN's agents act at test time (and as PPO trained it);
# its argmax (greedy) is reported beside. On validation the sampled policy's seeds spread half as much
# (eval/objnav/learner_pilot/: sd 3.4 against 6.2 points over 6 seeds).
PRIMARY_POLICY = "sampled"

# The papers' own figures beside ours (their simulators, houses and horizons: a reference, not a match).
PAPER_TABLES = {
  "distil-adapt Table 1 (AI2-THOR, unseen scenes; success / SPL, all and L≥5)": {
    "gcn_input": "35.13 / 15.47, 22.25 / 11.37 (GCN)",
    "gtn_critic": "– (the paper's full method adapts at test time: gtn_critic_savn's row)",
    "savn": "40.86 / 16.15, 28.70 / 13.91 (SAVN)",
    "gtn_critic_savn": "43.8 / 17.27, 33.68 / 15.39 (ours)",
  },
  "MGRL Table 1 (AI2-THOR success, test 1 / 2 / 3)": {
    "random": "50.4 / 36.4 / 55.67",
    "a2c": "59.9 / 58.8 / 58.89",
    "mgrl": "61.4 / 64.4 / 61.22",
  },
  "MGRL Table 2 (success, new scenes)": {"gcn_input": "56.9 (Yang et al.)", "mgrl": "60.12"},
  "MGRL Table 3 (success, seen / new scenes)": {"mgrl": "73.2 / 60.12", "mgrl_graph_only": "71.0 / 63.12"},
}
LAYOUTS = {  # our rows in each paper's layout
  "distil-adapt": ("random", "a2c", "gcn_input", "gtn_policy", "gtn_input", "gtn_critic"),
  "MGRL": ("random", "a2c", "gcn_input", "mgrl_graph_only", "mgrl"),
}
SAVN_LAYOUTS = {"distil-adapt": ("random", "a2c", "gcn_input", "savn", "gtn_critic", "gtn_critic_savn")}


def trained_as(agent: str, algo: str) -> str:
  """The run that plays a claim's agent under `algo`: the claims name the papers' A2C runs ("a2c" the plain
  network); under another algorithm the same agents' runs (run_name)."""
  if algo == "a2c" or agent == "random":
    return agent
  return run_name(algo, "plain" if agent == "a2c" else agent)


def claims(outcomes: dict, algo: str = "a2c", unseen_targets: bool = True) -> list[dict]:
  """The claims whose two agents were run under `algo`, for the policy sampled from π (the primary measure) and
  its argmax: outcomes {split: {run: {"success", "spl", "steps": (S, E)}}} (sampled runs named `<run>_sampled`)
  -> [{paper, claim, policy, primary split (the paper's own), reported, split: {metric: {diff, ci, verdict}}}]. A
  primary test (PRIMARY_POLICY, the claim's split, success) wider than its goal (HALF_WIDTH_GOAL; ADAPTATION_GOAL
  for an adapting run against itself FROZEN) is "underpowered" with the seeds it would need. `unseen_targets`
  False: no claim is tested there (held-out targets' inputs never trained)."""
  out, splits = [], [s for s in SPLITS if s in outcomes and (unseen_targets or s != "unseen_targets")]
  for policy in (PRIMARY_POLICY, "greedy"):
    suffix = "_sampled" if policy == "sampled" else ""
    for paper, better, worse, claimed, reported in CLAIMS:
      better, worse = (a if a == "random" else trained_as(a, algo) + suffix for a in (better, worse))
      if not splits or not all(a in outcomes[splits[0]] for a in (better, worse)):
        continue
      row = {"paper": paper, "claim": f"{better} > {worse}", "policy": policy, "split": claimed, "reported": reported}
      goal = ADAPTATION_GOAL if worse.removesuffix(suffix).endswith(FROZEN) else HALF_WIDTH_GOAL
      for split in splits:
        a, b = outcomes[split][better], outcomes[split][worse]
        row[split] = {}
        same = all(np.array_equal(a[k], b[k]) for k in a)  # every paired episode alike, to its length
        for metric in ("success", "spl"):
          mean, half = paired(a[metric], b[metric])
          seeds = a[metric].shape[0]
          primary = (policy, split, metric) == (PRIMARY_POLICY, claimed, "success")
          row[split][metric] = {
            "diff": mean,
            "ci": half,
            "verdict": verdict(mean, half, seeds, same, goal if primary else None),
            "seeds_for_goal": seeds_needed(half, seeds, goal),
            "goal": goal,
          }
      out.append(row)
  return out


def _pct(x, ci=None) -> str:
  return f"{100 * x:+.1f}" + (f" ± {100 * ci:.1f}" if ci is not None else "")


def claims_table(rows: list[dict]) -> str:
  """Markdown: each claim, the paired success and SPL differences (points) per split and the verdicts."""
  lines = [
    "## The papers' orderings on jaxnav's houses (paired over the same episodes; mean ± 95 % half-width, points)",
    "",
    f"Each claim's primary test (pre-registered): the {PRIMARY_POLICY} policy's success on the split the paper makes "
    "it on (**bold**); "
    f"wider than ± {100 * HALF_WIDTH_GOAL:.0f} points there (± {100 * ADAPTATION_GOAL:.0f} for an adapting run "
    f"against itself with its inner steps off, `{FROZEN[1:]}`) it is underpowered.",
    "",
    "| paper | claim | split | Δ success | Δ SPL | verdict (success / SPL) | seeds for its goal (success) "
    "| the paper |",
    "|---|---|---|---|---|---|---|---|",
  ]
  for r in rows:
    for split in (s for s in SPLITS if s in r):
      s, p = r[split]["success"], r[split]["spl"]
      primary = split == r.get("split") and r.get("policy", PRIMARY_POLICY) == PRIMARY_POLICY
      name = f"**{split}**" if primary else split
      lines.append(
        f"| {r['paper']} | {r['claim']} | {name} | {_pct(s['diff'], s['ci'])} | "
        f"{_pct(p['diff'], p['ci'])} | {s['verdict']} / {p['verdict']} | {s.get('seeds_for_goal') or '–'} | "
        f"{r['reported']} |"
      )
  return "\n".join(lines) + "\n"


def paper_tables(summary: dict, layouts: dict = LAYOUTS, algo: str = "a2c") -> str:
  """Markdown: each paper's rows (success / SPL %, per split, and L≥5 on unseen_scenes) with the paper's own
  figures beside ours ('not run' where this run has no such agent; under `algo`'s runs)."""
  lines, splits = [], [s for s in SPLITS if s in next(iter(summary.values()), {})]
  if "unseen_scenes" not in splits:
    return ""
  for paper, agents in layouts.items():
    lines += [
      f"## In {paper}'s layout ({algo}): success / SPL (%) on jaxnav's splits, the paper's figures beside",
      "",
      "| agent | " + " | ".join(splits) + " | L≥5 (unseen_scenes) | the paper (AI2-THOR) |",
      "|---" * (len(splits) + 3) + "|",
    ]
    for a in agents:
      theirs = (
        "; ".join(
          f"{table[a]} ({name.split(' (')[0]})"
          for name, table in PAPER_TABLES.items()
          if name.startswith(paper) and a in table
        )
        or "–"
      )
      run = trained_as(a, algo)
      if run in summary:
        cells = [f"{100 * summary[run][s]['success']:.1f} / {100 * summary[run][s]['spl']:.1f}" for s in splits]
        u = summary[run]["unseen_scenes"]
        cells.append(f"{100 * u['success_l5']:.1f} / {100 * u['spl_l5']:.1f}")
      else:
        cells = ["not run"] * (len(splits) + 1)
      lines.append(f"| {run} | " + " | ".join(cells) + f" | {theirs} |")
    lines.append("")
  return "\n".join(lines) + "\n"
