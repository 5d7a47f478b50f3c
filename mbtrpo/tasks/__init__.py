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
from mbtrpo.tasks.halfcheetah import ENV_ID as HALFCHEETAH_ENV_ID
from mbtrpo.tasks.halfcheetah import halfcheetah_task
from mbtrpo.tasks.pothole import ENV_ID as POTHOLE_ENV_ID
from mbtrpo.tasks.pothole import PotholeRules, pothole_task
from mbtrpo.tasks.pothole_env import PotholeEnv, PotholeLayout

if POTHOLE_ENV_ID not in gym.registry:
    gym.register(id=POTHOLE_ENV_ID, entry_point="mbtrpo.tasks.pothole_env:PotholeEnv")

if HALFCHEETAH_ENV_ID not in gym.registry:
    # The entry point is a function, so gymnasium's env checker and time limit wrap the inner
    # HalfCheetah-v5 (made by gym.make inside) rather than this wrapper twice.
    gym.register(
        id=HALFCHEETAH_ENV_ID,
        entry_point="mbtrpo.tasks.halfcheetah:make_halfcheetah_env",
        disable_env_checker=True,
        order_enforce=False,
    )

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
