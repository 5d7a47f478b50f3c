"""The trained TRPO policy on disk, without pickles.

:func:`save_policy` writes its weights as a torch state_dict (read back with
``weights_only=True``) and its normaliser's statistics as plain arrays (``.npz``, read back with
``allow_pickle=False``); :func:`load_policy` rebuilds the policy with
:func:`~mbtrpo.core.learner.build_trpo` from the run's own configuration and loads them.
sb3's own ``save`` pickles classes and functions, which run code when loaded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from sb3_contrib import TRPO
from stable_baselines3.common.vec_env import VecNormalize

from mbtrpo.config.sections import LearnerConfig
from mbtrpo.core.learner import build_trpo
from mbtrpo.core.learner_state import normaliser_arrays, set_normaliser
from mbtrpo.tasks.base import Task

POLICY_FILE = "trpo_policy.pt"
"""The TRPO policy's weights: ``{"state_dict": ...}`` of tensors only (``torch.save``)."""
NORMALISER_FILE = "vecnormalize.npz"
"""The VecNormalize statistics and constants as arrays (``numpy.savez``, no object arrays)."""


def save_policy(model: TRPO, folder: Path) -> list[str]:
    """Write ``model``'s policy weights and, when it has one, its VecNormalize statistics into
    the existing ``folder``; returns the names written.

    Nothing written needs a pickle to be read back: tensors in a torch file, arrays in an
    ``.npz`` (sb3's own ``save`` pickles classes and functions, which run code when loaded).
    """
    torch.save({"state_dict": model.policy.state_dict()}, folder / POLICY_FILE)
    env = model.get_env()
    if not isinstance(env, VecNormalize):
        return [POLICY_FILE]
    np.savez(folder / NORMALISER_FILE, **normaliser_arrays(env))  # type: ignore[arg-type]
    return [POLICY_FILE, NORMALISER_FILE]


def load_policy(
    folder: Path, task: Task, config: LearnerConfig, seed: int, log_std_init: float
) -> TRPO:
    """The policy :func:`save_policy` wrote into ``folder``, rebuilt by :func:`build_trpo` with
    the run's settings (``seed``, ``log_std_init``: as the run built it) and its weights and
    normaliser statistics loaded; the normaliser's statistics are frozen (``training`` off).

    Building seeds Python's, numpy's and torch's global streams with ``seed``, as sb3's
    ``TRPO.load`` of the run's ``trpo.zip`` did. Raises ``ValueError`` when the files do not
    fit the configuration (another architecture, a normaliser where the run had none, or none
    where it had one), and torch's or numpy's own errors for a file that is not one of theirs.
    """
    saved = torch.load(folder / POLICY_FILE, weights_only=True, map_location="cpu")
    if not isinstance(saved, dict) or not isinstance(saved.get("state_dict"), dict):
        raise ValueError(f"{POLICY_FILE} holds no state_dict")
    model = build_trpo(task, config, seed, log_std_init)
    model.policy.load_state_dict(saved["state_dict"])  # strict: every tensor, every shape
    env = model.get_env()
    stored = (folder / NORMALISER_FILE).exists()
    if isinstance(env, VecNormalize) != stored:
        having = "has" if stored else "lacks"
        raise ValueError(f"the run {having} a {NORMALISER_FILE}; its configuration disagrees")
    if isinstance(env, VecNormalize):
        _load_normaliser(env, folder / NORMALISER_FILE)
    return model


def _load_normaliser(env: VecNormalize, path: Path) -> None:
    """Set ``env``'s statistics and constants from :data:`NORMALISER_FILE` and freeze them."""
    with np.load(path, allow_pickle=False) as arrays:
        values = {name: arrays[name] for name in arrays.files}
    set_normaliser(env, values, path.name)
    env.training = False
