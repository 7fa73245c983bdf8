"""Every task of the registry end to end on a tiny budget: `jaxnav.train` writes its summary, table and
checkpoints, then `jaxnav.eval` re-scores the checkpoints and reproduces the summary's scores exactly."""

import json

import pytest
from tiny import CASES

from jaxnav.eval import main as eval_main
from jaxnav.tasks import TASKS

NOT_SCORES = {"run", "eval_s"}  # timings differ between any two runs


def test_every_registered_task_has_a_case():
  assert set(CASES) == set(TASKS)


@pytest.mark.parametrize("task", list(CASES), ids=lambda t: "-".join(t))
def test_train_then_eval_reproduces_the_scores(task, trained, tmp_path):
  base, out = trained(*task)
  required = CASES[task][2]
  summary = json.loads((out / "summary.json").read_text())
  for key, subkeys in required.items():
    assert subkeys <= set(summary[key]), (key, sorted(summary[key]))
  assert (out / "table.md").read_text().strip() and list((out / "checkpoints").iterdir())
  if not TASKS[task].scored:
    return
  again = tmp_path / "eval"
  assert eval_main(base + ["--checkpoint", str(out), "--out", str(again)]) == 0
  rescored = json.loads((again / "summary.json").read_text())
  shared = (set(summary) & set(rescored)) - NOT_SCORES
  assert set(required) <= shared
  assert {k: rescored[k] for k in shared} == {k: summary[k] for k in shared}
