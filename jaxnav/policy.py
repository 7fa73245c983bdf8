"""Trained agents as policies: `load_policy(run)` gives a jitted act(obs, carry) -> (action, carry) for one env."""

import json
from pathlib import Path

from jaxnav import checkpoint
from jaxnav.workflow import Policy, checkpoint_files, run_spec


def load_policy(path, agent: str | None = None, seed: int | None = None, sample: bool = False, spec=None) -> Policy:
  """The policy of a `jaxnav.train` run directory (or one checkpoint file): `agent` (default: the run's best on
  validation) at `seed` (default: its best seed there); `sample` draws actions from pi, else takes the argmax;
  `spec` the houses it was trained on (default: the run's config.json's, else the built-in default).

    policy = jaxnav.load_policy("eval/weights/objnav_mgrl")
    env = gymnasium.make("jaxnav/ObjectNav-v0"); obs, _ = env.reset(seed=0); carry = policy.initial_carry()
    action, carry = policy.act(obs, carry); obs, reward, terminated, truncated, info = env.step(action)
  """
  from jaxnav.tasks import POLICIES  # the registry: which tasks' runs can act

  path = Path(path)
  task = checkpoint.read_meta(checkpoint_files(path)[0]).get("task")
  if task not in POLICIES:
    raise checkpoint.CheckpointError(f"{path}: a run of task {task!r}; policies load from {', '.join(POLICIES)} runs")
  return POLICIES[task](path, run_spec(path, spec), agent, seed, sample)


def export_policy(path, out, agent: str | None = None, seed: int | None = None, spec=None) -> Path:
  """Writes one agent's one seed (the defaults as `load_policy`'s) from run `path` as a run directory of its own,
  `out`/checkpoints/AGENT.npz, that `load_policy(out)` reads: weights small enough to commit or share."""
  policy = load_policy(path, agent, seed, spec=spec)  # resolves the defaults and checks that the weights load
  path = Path(path)
  for f in checkpoint_files(path):
    meta = checkpoint.read_meta(f)
    if meta.get("policy", f.stem) == policy.agent:
      source = {"run": path.as_posix(), "seed": policy.seed}
      mine = {**meta, "config": {**meta["config"], "seeds": 1}, "exported": source}
      written = checkpoint.take_seed(f, Path(out) / "checkpoints" / f"{policy.agent}.npz", policy.seed, mine)
      if (path / "config.json").is_file():  # the houses it was trained on, for load_policy(out)
        run = json.loads((path / "config.json").read_text())
        (Path(out) / "config.json").write_text(json.dumps({"spec": run.get("spec")}, indent=2) + "\n")
      return written
  raise checkpoint.CheckpointError(f"{path}: no checkpoint of {policy.agent}")
