"""The keys task (Sünderhauf 2019): graph-level object search on semantic maps, its study and text-MAML on it."""
from jaxnav.tasks.keys import report
from jaxnav.tasks.keys.config import KeysConfig, MamlConfig, validate_keys, validate_maml
from jaxnav.tasks.keys.run import maml_checkpoints, run_maml, run_study, study_checkpoints
from jaxnav.workflow import Task

STUDY = Task(KeysConfig, validate_keys, run_study, agents=("gcn",), resumable=True, shards=lambda cfg: cfg.agents,
             checkpoints=study_checkpoints, load=report.load, evaluate=report.evaluate)
MAML = Task(MamlConfig, validate_maml, run_maml, agents=("gcn",), resumable=True, checkpoints=maml_checkpoints)
