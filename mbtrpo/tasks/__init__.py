"""Tasks: gymnasium environments with batched rewards for planning. See :mod:`mbtrpo.tasks.base`.

Importing this package imports no torch: validating a configuration (a sweep's driver, every
CLI error path) needs the registry and the options models only. The Pothole rules, batched in
torch, are imported when a Pothole task is first built, or named (``PotholeRules``,
``pothole_task``).
"""

from typing import Any

from mbtrpo.environments import POTHOLE_ENV_ID, register_environments
from mbtrpo.tasks.base import (
    Task,
    behaviour_filter_problem,
    make_task,
    normalise_task_options,
    register_task,
    task_gaits,
    task_measures,
    task_names,
    task_options_model,
    task_problem,
)
from mbtrpo.tasks.halfcheetah import ENV_ID as HALFCHEETAH_ENV_ID
from mbtrpo.tasks.halfcheetah import HalfCheetahOptions, halfcheetah_task
from mbtrpo.tasks.pothole_env import PotholeEnv, PotholeLayout
from mbtrpo.tasks.pothole_options import LAYOUTS, PotholeOptions
from mbtrpo.types import BatchedPredicate, BatchedReward

register_environments()


def _pothole_task(options: PotholeOptions) -> Task:
    from mbtrpo.tasks.pothole import pothole_task

    return pothole_task(options)


def __getattr__(name: str) -> Any:
    """``PotholeRules`` and ``pothole_task``, imported (with torch) when first named."""
    if name in ("PotholeRules", "pothole_task"):
        from mbtrpo.tasks import pothole

        return getattr(pothole, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


register_task("pothole", _pothole_task, PotholeOptions)
register_task("halfcheetah", halfcheetah_task, HalfCheetahOptions)
BUILT_IN_TASKS = ("pothole", "halfcheetah")
"""The tasks this package registers; any other comes from a user's module (``--import``)."""

__all__ = [
    "HALFCHEETAH_ENV_ID",
    "LAYOUTS",
    "POTHOLE_ENV_ID",
    "BatchedPredicate",
    "BatchedReward",
    "HalfCheetahOptions",
    "PotholeEnv",
    "PotholeLayout",
    "PotholeOptions",
    "PotholeRules",
    "Task",
    "behaviour_filter_problem",
    "halfcheetah_task",
    "make_task",
    "normalise_task_options",
    "pothole_task",
    "register_task",
    "task_gaits",
    "task_measures",
    "task_names",
    "task_options_model",
    "task_problem",
]
