"""The embodied object-goal navigation task in the batched MJX houses (today: its random-agent baseline)."""
from jaxnav.tasks.objnav.config import ObjNavConfig, validate
from jaxnav.tasks.objnav.run import run_random
from jaxnav.workflow import Task

RANDOM = Task(ObjNavConfig, validate, run_random, agents=("random",))
