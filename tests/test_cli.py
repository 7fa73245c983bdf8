"""Every task of the registry end to end on a tiny budget: `jaxnav.train` writes its summary, table and
checkpoints, then `jaxnav.eval` re-scores the checkpoints and reproduces the summary's scores exactly."""

import json

import pytest
from tiny import tiny_toml

from jaxnav.eval import main as eval_main
from jaxnav.tasks import TASKS
from jaxnav.train import main as train_main

# (task, meta) -> (flags of a tiny run on the two-room house, what its summary must hold: {key: required subkeys})
CASES = {
  ("keys", "none"): (
    "--models 2 --inits 2 --train-episodes 60 --eval-episodes 8 --houses 16 --pretrain-steps 0 "
    "--embodied-episodes 2 --log-every 5",
    {"unseen_envs": {"gcn", "random", "oracle"}, "embodied": {"gcn", "random", "oracle"}},
  ),
  ("keys", "maml"): (
    "--seeds 2 --iterations 2 --meta-batch 2 --trajectories 2 --houses 4 --train-models 2 --unseen-models 2 "
    "--eval-tasks 2 --task-episodes 4 --adapt-updates 2 --log-every 1",
    {"unseen_target": {"maml", "no_adapt", "finetune", "scratch"}},
  ),
  ("objnav", "none"): (
    "--algo ppo --envs 8 --rollout 5 --env-steps 200 --pool 8 --eval-episodes 8 "
    "--c-twin-episodes 2 --trajectories 2 --eval-horizon 20 --hidden 16 --minibatches 2 --epochs 1 --log-every 5",
    {"ppo": {"seen_scenes", "unseen_scenes", "unseen_targets"}, "c_twin": {"ppo"}},
  ),
  ("objnav", "savn"): (
    "--agent savn --envs 4 --episodes 8 --pool 8 --eval-episodes 4 --trajectories 2 --train-horizon 24 "
    "--eval-horizon 24 --hidden 8 --log-every 1",
    {"savn": {"seen_scenes", "unseen_scenes", "unseen_targets"}, "random": {"unseen_scenes"}},
  ),
  ("objnav", "maml"): (
    "--iterations 2 --meta-batch 2 --trajectories 2 --houses 4 --eval-tasks 2 --task-episodes 2 --adapt-updates 2 "
    "--train-horizon 12 --hidden 8 --log-every 1",
    {"maml": {"unseen_target", "unseen_scene_type", "both_unseen"}, "no_adapt": {"both_unseen"}},
  ),
  ("roomnav", "none"): (
    "--core ff --algo a2c --env-steps 2560 --envs 16 --rollout 20 --pool 64 --prior-houses 32 "
    "--validation-episodes 8 --psi-search-rounds 0 --controller-updates 1 --controller-envs 4 "
    "--controller-horizon 60 --horizons 60,120 --exploration-steps 30 --eval-episodes 8 --roadmap-episodes 8 "
    "--log-every 4",
    {"brm": {"H60", "H120"}, "lstm_controller": {"H60"}, "random": {"H120"}},
  ),
}
NOT_SCORES = {"run", "eval_s"}  # timings differ between any two runs


def test_every_registered_task_has_a_case():
  assert set(CASES) == set(TASKS)


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
  path = tmp_path_factory.mktemp("spec") / "tiny.toml"
  path.write_text(tiny_toml())
  return path


# objnav --meta maml traces for ~5 minutes (the vmapped nested scans of its episodes): opt-in with `-m slow`
SLOW = {("objnav", "maml")}


@pytest.mark.parametrize(
  "task", [pytest.param(t, marks=[pytest.mark.slow] if t in SLOW else []) for t in CASES], ids=lambda t: "-".join(t)
)
def test_train_then_eval_reproduces_the_scores(task, spec_file, tmp_path):
  flags, required = CASES[task]
  out = tmp_path / "run"
  base = ["--task", task[0], "--meta", task[1], "--spec", str(spec_file)]
  assert train_main(base + flags.split() + ["--out", str(out)]) == 0
  summary = json.loads((out / "summary.json").read_text())
  for key, subkeys in required.items():
    assert subkeys <= set(summary[key]), (key, sorted(summary[key]))
  assert (out / "table.md").read_text().strip() and list((out / "checkpoints").iterdir())
  if TASKS[task].evaluate is None:
    return
  again = tmp_path / "eval"
  assert eval_main(base + ["--checkpoint", str(out), "--out", str(again)]) == 0
  rescored = json.loads((again / "summary.json").read_text())
  shared = (set(summary) & set(rescored)) - NOT_SCORES
  assert set(required) <= shared
  assert {k: rescored[k] for k in shared} == {k: summary[k] for k in shared}
