"""Tiny settings the tests share: a two-room house spec, an objnav config that trains in seconds, and every
registered task's tiny end-to-end run (flags, what its summary must hold)."""

import tomllib

from jaxnav.algos.on_policy import Learning
from jaxnav.nn.actor_critic import Network
from jaxnav.spec import DEFAULT_SPEC_PATH, parse_spec
from jaxnav.tasks.objnav.config import ObjNavConfig, Scenes


def tiny_toml() -> str:
  """Two rooms, 9 rays, 30-step episodes: a house small enough to learn in seconds (the default spec edited)."""
  text = DEFAULT_SPEC_PATH.read_text()
  for old, new in (
    ("grid = [3, 3]", "grid = [1, 2]"),
    ("min_rooms = 5", "min_rooms = 2"),
    ("max_rooms = 8", "max_rooms = 2"),
    ("rays = 33", "rays = 9"),
    ("max_steps = 100", "max_steps = 30"),
  ):
    assert old in text, old
    text = text.replace(old, new)
  return text


def tiny_spec():
  return parse_spec(tomllib.loads(tiny_toml()))


def tiny_config(**kw) -> ObjNavConfig:
  return ObjNavConfig(
    envs=32,
    rollout=10,
    seeds=2,
    env_steps=32 * 10 * 120,
    learning=Learning(lr=3e-3, entropy=0.01),
    network=Network(hidden=32),
    scenes=Scenes(pool=32, train_horizon=30, eval_horizon=30),
    **kw,
  )


KEYS_TINY = (  # on one device: tests/test_workflow.py shards against it and compares resumed runs bit for bit
  "--models 2 --inits 2 --train-episodes 60 --eval-episodes 8 --houses 16 --log-every 5 --checkpoint-every 10 "
  "--devices 1"
).split()
KEYS_FULL = KEYS_TINY + ["--pretrain-steps", "100", "--embodied-episodes", "2"]  # both variants, the robot too
KEYS_MAML = (
  "--seeds 2 --iterations 4 --meta-batch 2 --trajectories 4 --houses 4 --train-models 2 --unseen-models 2 "
  "--eval-tasks 2 --task-episodes 8 --adapt-updates 2 --onehot-ablation --log-every 2"
).split()

# (task, meta) -> (spec: "tiny" (the two-room house) or "default", flags of its tiny run, what its summary must
# hold: {key: required subkeys}). The keys runs are also tests/test_workflow.py's and tests/test_keys_maml.py's.
CASES = {
  ("keys", "none"): (
    "default",
    KEYS_FULL + ["--tensorboard"],
    {"unseen_envs": {"gcn", "random", "oracle"}, "embodied": {"gcn", "random", "oracle"}},
  ),
  ("keys", "maml"): ("default", KEYS_MAML, {"maml": {"unseen_target", "unseen_model", "both_unseen"}}),
  ("objnav", "none"): (
    "tiny",
    "--algo ppo --agent plain --envs 8 --rollout 5 --env-steps 200 --pool 8 --eval-episodes 8 --c-twin-episodes 2 "
    "--trajectories 2 --eval-horizon 20 --hidden 16 --minibatches 2 --epochs 1 --log-every 5".split(),
    {"ppo": {"seen_scenes", "unseen_scenes", "unseen_targets"}, "c_twin": {"ppo"}},
  ),
  ("objnav", "savn"): (
    "tiny",
    "--agent savn --envs 4 --episodes 8 --pool 8 --eval-episodes 4 --trajectories 2 --train-horizon 24 "
    "--eval-horizon 24 --hidden 8 --log-every 1 --start-steps 80 --start-envs 4".split(),
    {"savn": {"seen_scenes", "unseen_scenes", "unseen_targets"}, "random": {"unseen_scenes"}},
  ),
  ("objnav", "maml"): (
    "tiny",
    "--iterations 2 --meta-batch 2 --trajectories 2 --houses 4 --eval-tasks 2 --task-episodes 2 --adapt-updates 2 "
    "--train-horizon 12 --hidden 8 --log-every 1 --first-order --start-steps 80 --start-envs 4 --pool 8 "
    "--success auto --adapt-lrs 0.01,0.1 --adapt-stop validation".split(),
    {"auto": {"maml", "no_adapt", "claims"}, "run": {"start_plain", "auto"}},
  ),
  ("roomnav", "none"): (
    "tiny",
    "--core ff --algo a2c --env-steps 2560 --envs 16 --rollout 20 --pool 64 --prior-houses 32 "
    "--validation-episodes 8 --psi-search-rounds 0 --controller-updates 1 --controller-envs 4 "
    "--controller-horizon 60 --horizons 60,120 --exploration-steps 30 --eval-episodes 8 --roadmap-episodes 8 "
    "--log-every 4".split(),
    {"brm": {"H60", "H120"}, "lstm_controller": {"H60"}, "random": {"H120"}},
  ),
}
