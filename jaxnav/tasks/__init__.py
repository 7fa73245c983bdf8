"""The registry of tasks the CLIs run: (task, meta-learning) -> its Task record. A new task is a package + a line."""
from jaxnav.tasks import keys, objnav

TASKS = {
    ("keys", "none"): keys.STUDY,
    ("keys", "maml"): keys.MAML,
    ("objnav", "none"): objnav.RANDOM,
}
