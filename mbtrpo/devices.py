"""Which torch device a run's dynamics model and planners use (the ``device`` setting)."""

from __future__ import annotations

import torch

from mbtrpo.config import PLANNER_OF_METHOD, ConfigError, ExperimentConfig


def resolve_device(config: ExperimentConfig) -> torch.device:
    """The device of ``config.device``: ``auto`` is CUDA when torch sees a GPU, else the CPU.

    int8 planning is CPU only, so ``auto`` with int8 is the CPU; a method without a teacher
    (``trpo``) has no model and runs on the CPU whatever the setting. Raises :class:`ConfigError`
    when ``cuda`` is asked for and torch sees no GPU. Under Ray, a trial sees a GPU only when
    the sweep gives it one (``gpus_per_trial``).
    """
    if config.device == "cpu" or PLANNER_OF_METHOD[config.method] is None:
        return torch.device("cpu")
    available = torch.cuda.is_available()
    if config.device == "cuda":
        if not available:
            raise ConfigError("device: cuda was asked for but torch sees no GPU; use auto or cpu")
        return torch.device("cuda")
    if available and config.dynamics.planning_precision != "int8":
        return torch.device("cuda")
    return torch.device("cpu")
