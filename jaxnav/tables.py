"""Markdown tables of text-MAML's study, for every task that runs it: each method after adaptation per scenario,
beside the paper's figures, then the paired claims with their verdicts (jaxnav.algos.text_maml's summary)."""

from jaxnav.algos.text_maml import METHODS


def percent(x: float, ci: float | None = None, sign: bool = False) -> str:
  """x (and its ± half-width) in points, one decimal; `sign`: + for a positive x (a difference)."""
  return f"{100 * x:{'+' if sign else ''}.1f}" + (f" ± {100 * ci:.1f}" if ci is not None else "")


def _cell(r: dict, fields: dict) -> str:
  """ "first field ± ci / other fields" of one summary row; fields {name: unit}, "%" in points."""
  parts = []
  for i, (f, unit) in enumerate(fields.items()):
    ci = r[f + "_ci"] if i == 0 else None
    parts.append(
      percent(r[f], ci) if unit == "%" else f"{r[f]:.1f}" + (f" ± {ci:.1f}" if ci is not None else "") + f" {unit}"
    )
  return " / ".join(parts)


def claim_rows(title: str, rows: list, scenarios: tuple, claim_fields: tuple, source: bool = False) -> list:
  """A table section's lines: each claim's paired difference in every claim field, per scenario, with its
  verdicts (and, with `source`, what the claim rests on)."""
  lines = [
    "",
    f"## {title}",
    "",
    "| claim | scenario | "
    + " | ".join(f"Δ {f}" for f in claim_fields)
    + " | verdict |"
    + (" source |" if source else ""),
    "|---" * (len(claim_fields) + 3 + source) + "|",
  ]
  for row in rows:
    for scenario in scenarios:
      d = [row[scenario][f] for f in claim_fields]
      cells = [percent(x["diff"], x["ci"], sign=True) for x in d] + [" / ".join(x["verdict"] for x in d)]
      cells += [row["reported"]] if source else []
      lines.append(f"| {row['claim']} | {scenario} | " + " | ".join(cells) + " |")
  return lines


def table(summary: dict, scenarios: tuple, fields: dict, claim_fields: tuple, title: str, paper: dict | None = None):
  """Markdown: each field after adaptation per scenario and method (fields {name: unit}; "%" in points), the
  paper's figures beside where given ({"name": ..., scenario: ...}), then MAML's paired claims and verdicts."""
  seeds = summary["maml"][scenarios[0]]["seeds"]
  names = " / ".join(f + (f" ({u})" if u not in ("%", f) else "") for f, u in fields.items())
  lines = [
    f"{title}: {names} (± 95 %, {'over seeds' if seeds > 1 else 'over tasks'}; {seeds} seed(s))",
    "",
    "| scenario | " + " | ".join(METHODS) + (f" | {paper['name']} |" if paper else " |"),
    "|---" * (len(METHODS) + 1 + bool(paper)) + "|",
  ]
  for scenario in scenarios:
    cells = [_cell(summary[m][scenario], fields) for m in METHODS] + ([paper[scenario]] if paper else [])
    lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
  lines += claim_rows(
    "Adaptation's own effect: after − before, the same start and episodes (primary; points)",
    summary.get("adaptation", []),  # summaries written before these claims have none
    scenarios,
    claim_fields,
  )
  lines += claim_rows(
    "MAML against each other method (paired over the same tasks and episodes; points)",
    summary["claims"],
    scenarios,
    claim_fields,
    source=True,
  )
  return "\n".join(lines) + "\n"
