"""Tasks: gymnasium environments with batched rewards for planning. See :mod:`mbtrpo.tasks.base`."""

import gymnasium as gym

from mbtrpo.tasks.base import (
    BatchedPredicate,
    BatchedReward,
    Task,
    make_task,
    register_task,
    task_names,
)
from mbtrpo.tasks.pothole import ENV_ID as POTHOLE_ENV_ID
from mbtrpo.tasks.pothole import PotholeRules, pothole_task
from mbtrpo.tasks.pothole_env import PotholeEnv, PotholeLayout

if POTHOLE_ENV_ID not in gym.registry:
    gym.register(id=POTHOLE_ENV_ID, entry_point="mbtrpo.tasks.pothole_env:PotholeEnv")

register_task("pothole", pothole_task)

__all__ = [
    "POTHOLE_ENV_ID",
    "BatchedPredicate",
    "BatchedReward",
    "PotholeEnv",
    "PotholeLayout",
    "PotholeRules",
    "Task",
    "make_task",
    "pothole_task",
    "register_task",
    "task_names",
]
