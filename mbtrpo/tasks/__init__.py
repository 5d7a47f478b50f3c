"""Tasks: gymnasium environments with batched rewards for planning. See :mod:`mbtrpo.tasks.base`."""

from mbtrpo.environments import register_environments
from mbtrpo.tasks.base import (
    BatchedPredicate,
    BatchedReward,
    Task,
    make_task,
    register_task,
    task_names,
)
from mbtrpo.tasks.halfcheetah import ENV_ID as HALFCHEETAH_ENV_ID
from mbtrpo.tasks.halfcheetah import halfcheetah_task
from mbtrpo.tasks.pothole import ENV_ID as POTHOLE_ENV_ID
from mbtrpo.tasks.pothole import PotholeRules, pothole_task
from mbtrpo.tasks.pothole_env import PotholeEnv, PotholeLayout

register_environments()

register_task("pothole", pothole_task)
register_task("halfcheetah", halfcheetah_task)

__all__ = [
    "HALFCHEETAH_ENV_ID",
    "POTHOLE_ENV_ID",
    "BatchedPredicate",
    "BatchedReward",
    "PotholeEnv",
    "PotholeLayout",
    "PotholeRules",
    "Task",
    "halfcheetah_task",
    "make_task",
    "pothole_task",
    "register_task",
    "task_names",
]
