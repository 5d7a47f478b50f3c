"""Tasks: gymnasium environments with batched rewards for planning. See :mod:`mbtrpo.tasks.base`."""

from mbtrpo.environments import register_environments
from mbtrpo.tasks.base import (
    BatchedPredicate,
    BatchedReward,
    Task,
    make_task,
    normalise_task_options,
    register_task,
    task_names,
    task_options_model,
)
from mbtrpo.tasks.halfcheetah import ENV_ID as HALFCHEETAH_ENV_ID
from mbtrpo.tasks.halfcheetah import halfcheetah_task
from mbtrpo.tasks.pothole import ENV_ID as POTHOLE_ENV_ID
from mbtrpo.tasks.pothole import PotholeRules, pothole_task
from mbtrpo.tasks.pothole_env import PotholeEnv, PotholeLayout
from mbtrpo.tasks.pothole_options import LAYOUTS, PotholeOptions

register_environments()

register_task("pothole", pothole_task, PotholeOptions)
register_task("halfcheetah", halfcheetah_task)

__all__ = [
    "HALFCHEETAH_ENV_ID",
    "LAYOUTS",
    "POTHOLE_ENV_ID",
    "BatchedPredicate",
    "BatchedReward",
    "PotholeEnv",
    "PotholeLayout",
    "PotholeOptions",
    "PotholeRules",
    "Task",
    "halfcheetah_task",
    "make_task",
    "normalise_task_options",
    "pothole_task",
    "register_task",
    "task_names",
    "task_options_model",
]
