"""The registry of studies the CLIs run: (task, meta-learning) -> its Study. A new task is a package + a line."""

from jaxnav.tasks.keys.run import MAML as KEYS_MAML
from jaxnav.tasks.keys.run import STUDY as KEYS_STUDY
from jaxnav.tasks.objnav import benchmark as objnav_benchmark
from jaxnav.tasks.objnav.maml_run import MAML as OBJNAV_MAML
from jaxnav.tasks.objnav.policy import load_policy as objnav_policy
from jaxnav.tasks.objnav.run import STUDY as OBJNAV_STUDY
from jaxnav.tasks.objnav.savn_run import SAVN as OBJNAV_SAVN
from jaxnav.tasks.roomnav import benchmark as roomnav_benchmark
from jaxnav.tasks.roomnav.run import ROOMNAV

TASKS = {
  ("keys", "none"): KEYS_STUDY,
  ("keys", "maml"): KEYS_MAML,
  ("objnav", "none"): OBJNAV_STUDY,
  ("objnav", "savn"): OBJNAV_SAVN,
  ("objnav", "maml"): OBJNAV_MAML,
  ("roomnav", "none"): ROOMNAV,
}

POLICIES = {"objnav": objnav_policy}  # task -> (run path, spec, agent, seed, sample) -> jaxnav.policy.Policy
BENCHMARKS = {
  "objnav": objnav_benchmark,
  "roomnav": roomnav_benchmark,
}  # task -> its frozen benchmarks (load, evaluate, score_run, table, ...)
