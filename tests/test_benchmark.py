"""The frozen benchmarks: their files load without the house generator and match their hashes, the stored episodes
replay as the committed rows say (and the MuJoCo C twin agrees), a generator change is reported, a foreign
callable is scored, a RoomNav row weights its door bins, and the committed table is the one its rows make."""

import json
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxnav.benchmark as b
from jaxnav import frozen, layout
from jaxnav.envs.objnav import DONE, ObjectNav
from jaxnav.spec import SpecError
from jaxnav.tasks.objnav import benchmark as objnav_benchmark
from jaxnav.tasks.objnav import evaluate as ev
from jaxnav.tasks.objnav.run import load as load_run
from jaxnav.tasks.objnav.trainer import make_net
from jaxnav.tasks.roomnav import benchmark as roomnav_benchmark
from jaxnav.tasks.roomnav import guided

REPO = Path(__file__).parents[1]
ROWS = REPO / "eval" / "benchmark" / "objnav-v1"
PPO = REPO / "jaxnav" / "weights" / "objnav_ppo"


def test_the_benchmark_loads_without_the_generator_and_checks_its_hashes(monkeypatch, tmp_path):
  def gone(*args, **kwargs):
    raise AssertionError("the house generator was called")

  for name in ("make_generator", "sample_layout"):
    monkeypatch.setattr(layout, name, gone)
  monkeypatch.setattr(ObjectNav, "sample_params", gone)
  m = frozen.manifest("objnav-v1")
  for split in ("val", "test"):
    episodes = b.load("objnav-v1", split)
    assert episodes.layout_seeds.size == m["splits"][split]["episodes"] >= 500
    assert episodes.tasks.layout.node_dist.shape[0] == 500
    assert episodes.facts["optimal_steps"].min() >= m["protocol"]["min_moves"]
    assert episodes.spec.actions["max_steps"] == m["protocol"]["horizon"]
  assert len(set(b.load("objnav-v1", "val").layout_seeds) & set(b.load("objnav-v1", "test").layout_seeds)) == 0
  env = objnav_benchmark.env_of(episodes)  # plays the stored houses with the generator gone
  obs, _ = jax.jit(env.reset)(jax.random.key(0), jax.tree_util.tree_map(lambda x: x[0], episodes.tasks))
  assert obs["target"] == episodes.tasks.target[0] and np.isfinite(obs["depth"]).all()
  copy = tmp_path / "objnav-v1"
  shutil.copytree(frozen.FILES / "objnav-v1", copy)
  with np.load(copy / "test.npz") as f:
    arrays = {k: f[k] for k in f.files}
  arrays["target"] = (arrays["target"] + 1) % 4  # one field edited
  np.savez_compressed(copy / "test.npz", **arrays)
  with pytest.raises(SpecError, match="changed since objnav-v1 was frozen"):
    objnav_benchmark.load("objnav-v1", "test", root=tmp_path)
  objnav_benchmark.load("objnav-v1", "val", root=tmp_path)  # the split left alone still loads
  rooms = b.load("roomnav-v1", "test")
  assert np.bincount(rooms.which).tolist() == [200, 200, 200] and rooms.share.sum() == pytest.approx(1.0)
  assert (rooms.doors[rooms.which == 0] == 1).all() and (rooms.doors[rooms.which == 2] >= 3).all()
  assert rooms.spec.actions["max_steps"] == 1000 and (rooms.metres > 0).all()


def test_a_roomnav_row_weights_the_door_bins_by_their_share():
  """Hand-made arrivals: every 1-door episode at step 100, the rest never: success within any H is the 1-door
  bin's share of all houses, 100 % in that bin and 0 in the others, over 2 seeds; the table shows it."""
  rooms = b.load("roomnav-v1", "test")
  steps = np.where(rooms.which == 0, 100, 1001)[None].repeat(2, 0)
  outcome = guided.Outcome(steps <= 1000, steps, np.ones_like(steps), None)
  row = roomnav_benchmark.results_row("roomnav-v1", "test", "hand", outcome, rooms, command="made by hand")
  assert row["metrics"]["success_H300"] == pytest.approx(rooms.share[0]) and row["seeds"] == 2
  assert row["metrics"]["success_H300_ci"] == pytest.approx(0.0)
  assert [d["mean"] for d in row["by_doors"]["H1000"]] == [1.0, 0.0, 0.0]
  line = roomnav_benchmark.table([row], "roomnav-v1").splitlines()[-1]
  assert line.startswith(f"| hand | test | 2 | {100 * rooms.share[0]:.1f} ± 0.0 |") and "100.0 ± 0.0" in line


def test_the_stored_episodes_replay_as_the_committed_row_and_the_c_twin_agrees():
  """The packaged PPO agent on the stored test episodes in MJX gives each episode the outcome its committed row
  records; its greedy policy on the MuJoCo C twin of the first 8 houses ends at least 7 of them the same way."""
  episodes = b.load("objnav-v1", "test")
  cfg, trained, _ = load_run(PPO, episodes.spec)
  kind, params = trained["ppo"]
  net = make_net(cfg.network, cfg.priors, episodes.spec, 4, kind)
  played = objnav_benchmark.play(episodes, net, params, "greedy")
  row = json.loads((ROWS / "ppo" / "ppo-test.json").read_text())
  success = np.asarray(played.success)[0]
  assert "".join("1" if s else "0" for s in success) == row["outcomes"]["success"][0]
  assert np.asarray(played.steps)[0].tolist() == row["outcomes"]["steps"][0]
  few = jax.tree_util.tree_map(lambda x: x[:8], episodes.tasks)
  twin = ev.c_twin(objnav_benchmark.env_of(episodes), net, params, few)
  assert (np.asarray(twin.success)[0] == success[:8]).sum() >= 7


def test_regenerating_the_houses_reports_a_generator_change(monkeypatch):
  same = objnav_benchmark.regenerate("objnav-v1", "test", 3)
  assert same == {"episodes": 3, "same": 3, "changed": [], "spec_changed": False}
  make = layout.make_generator

  def moved_spawn(spec, rules):  # a generator change: every spawn a little to the east
    draw = make(spec, rules)
    return lambda key: (lambda h: h.replace(spawn=h.spawn.at[0].add(0.01)))(draw(key))

  monkeypatch.setattr(layout, "make_generator", moved_spawn)
  moved = objnav_benchmark.regenerate("objnav-v1", "test", 3)
  assert moved == {"episodes": 3, "same": 0, "changed": ["layout.spawn"], "spec_changed": False}
  stored = b.load("objnav-v1").tasks
  bigger = np.pad(stored.layout.node_dist, ((0, 0), (0, 1), (0, 1)))
  wider = stored.replace(layout=stored.layout.replace(node_dist=bigger))
  report = frozen.compare(stored, wider)  # a leaf of another shape (a bigger roadmap): changed, not a crash
  assert report["changed"] == ["layout.node_dist"] and report["same"] == 0


def test_a_foreign_callable_is_scored_and_a_bad_action_named():
  """A callable that calls Done at once fails every episode (each needs a search) with a false stop after one
  step; it gets gymnasium's observations one at a time, or the batch's; an action out of range, of another shape
  or not whole is named; roomnav-v1 scores jaxnav runs only."""
  row = b.evaluate(lambda obs: DONE, "objnav-v1", "val", command="t")
  m = row["metrics"]
  assert (m["success"], m["false_stop"], m["length"]) == (0.0, 1.0, 1.0)
  assert row["episodes"] == 500 and row["seeds"] == 1 and row["command"] == "t"
  episodes = b.load("objnav-v1", "val")
  assert m["to_success"] == pytest.approx(episodes.facts["optimal_metres"].mean(), rel=1e-3)  # one turn: no metres
  seen = []
  one = objnav_benchmark.HostPolicy(lambda obs: seen.append(obs) or 1)
  batch = {
    "depth": np.ones((2, 5)),
    "classes": np.zeros((2, 5)),
    "views": np.zeros((2, 3, 4)),
    "room": np.zeros((2, 6)),
    "target": np.array([3, 4]),
  }
  assert one.act(batch).tolist() == [1, 1]
  assert seen[1]["target"] == 4 and isinstance(seen[1]["target"], int) and seen[1]["depth"].shape == (5,)
  assert objnav_benchmark.HostPolicy(lambda obs: obs["target"] - 3, batched=True).act(batch).tolist() == [0, 1]
  bad = objnav_benchmark.HostPolicy(lambda obs: [0, 9], batched=True)
  assert bad.act(batch).tolist() == [0, 0] and "action 9" in bad.error
  wrongs = (([0, 1, 2], "(3,) int64 for 2", [0, 0]), ([0.5, 1], "action 0.5", [0, 1]), ("move", "<U4 for 2", [0, 0]))
  for wrong, said, played in wrongs:  # a bad action is played as 0 (and raised at the end), a bad batch as all 0
    policy = objnav_benchmark.HostPolicy(lambda obs, w=wrong: w, batched=True)
    assert policy.act(batch).tolist() == played and said in policy.error
  with pytest.raises(SpecError, match="scores jaxnav runs only"):
    b.evaluate(lambda obs: 0, "roomnav-v1")


def test_the_commands_refuse_what_they_cannot_do(tmp_path, capsys):
  """Each names the problem in one line and exits 2, leaving nothing behind: a row already there, a benchmark or
  split that does not exist, a random baseline RoomNav does not have, a flag the benchmark fixes, a run of
  another task; a version that exists is never redrawn, and a failed freeze leaves no folder."""
  assert b.main(["random", "objnav-v1"]) == 2  # the committed row stays
  assert b.main(["random", "objnav-v1", "--split", "train", "--out", str(tmp_path / "r")]) == 2
  assert b.main(["random", "roomnav-v1"]) == 2 and b.main(["freeze", "objnav-v1"]) == 2
  from jaxnav import eval as eval_cli

  bench = ["--benchmark", "objnav-v1"]
  for argv in (["--benchmark", "objnav-v9"], [*bench, "--seed", "3"], ["--benchmark", "roomnav-v1"]):
    out = tmp_path / "e"
    assert eval_cli.main([*argv, "--checkpoint", str(PPO), "--out", str(out)]) == 2 and not out.exists()
  errors = [line for line in capsys.readouterr().err.splitlines() if line]
  assert len(errors) == 7 and all(line.startswith("error: ") for line in errors)
  assert "random-test.json exists" in errors[0] and "no split 'train'" in errors[1] and "--seed" in errors[5]
  with pytest.raises(SpecError, match="half-way"):
    with frozen.building("objnav-v9", "default", tmp_path) as partial:
      assert (partial / "spec.toml").is_file()
      raise SpecError("half-way")
  assert not list(tmp_path.glob("*objnav-v9*"))
  with frozen.building("objnav-v9", "default", tmp_path):
    pass
  assert (tmp_path / "objnav-v9" / "spec.toml").is_file()
  with pytest.raises(SpecError, match="never redrawn"):
    frozen.building("objnav-v9", "default", tmp_path).__enter__()


def test_the_committed_tables_are_the_ones_their_rows_make(tmp_path):
  for name in ("objnav-v1", "roomnav-v1"):
    out = tmp_path / f"{name}.md"
    assert b.main(["table", name, "--rows", str(ROWS.parent / name), "--out", str(out)]) == 0
    assert out.read_text() == (ROWS.parent / f"{name}.md").read_text()
  assert b.main(["table", "objnav-v9"]) == 2
  assert b.main(["check", "objnav-v1", "--episodes", "0"]) == 2
