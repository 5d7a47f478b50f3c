"""The types the wings share: batched task functions, the planners' model and planners.

Defined once here (as SB3's ``common/type_aliases.py`` and mbrl-lib's ``mbrl/types.py``), so that
the tasks, the planners and the teacher agree on shapes without importing one another. Shapes:
``B`` a batch, ``S`` the state size, ``A`` the action size.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:  # torch only where it runs: validating a config needs none of it
    import torch
    from torch import Tensor

BatchedReward = Callable[["Tensor", "Tensor", "Tensor"], "Tensor"]
"""``reward(state[B, S], action[B, A], next_state[B, S]) -> Tensor[B]`` (float)."""

BatchedPredicate = Callable[["Tensor", "Tensor", "Tensor"], "Tensor"]
"""``predicate(state[B, S], action[B, A], next_state[B, S]) -> Tensor[B]`` (bool)."""


EpisodeBehaviour = Callable[["Tensor", "Tensor", "Tensor"], dict[str, float]]
"""``behaviour(states[T, S], actions[T, A], next_states[T, S]) -> {measure: value}``.

Describes how a policy behaved in ONE episode, from its ``T >= 1`` real transitions in order
(float32 CPU tensors). Values are plain Python floats (NaN where a measure is undefined for that
episode); keys are short snake_case names, the same keys for every episode of a task.
"""

EpisodeGait = Callable[[Mapping[str, float]], "str | None"]
"""``gait(measures) -> name``: which gait (mode of moving) ONE episode shows, from its behaviour
measures (:data:`EpisodeBehaviour`'s output, as stored); None where the measures cannot tell
(a key missing or NaN). The names are the task's own words, e.g. ``"flipped"``.
"""


class NextStateModel(Protocol):
    """Anything that predicts next states: ``predict_next(state[B, S], action[B, A]) -> [B, S]``."""

    def predict_next(self, state: Tensor, action: Tensor) -> Tensor: ...


@dataclass(frozen=True)
class Plan:
    """The outcome of planning in one real state."""

    action: Tensor
    """First action of the chosen sequence, shape [A]."""
    predicted_return: float
    """Predicted sum of rewards of the chosen sequence over the horizon."""
    first_reward: float
    """Predicted reward of the chosen first action."""
    replans: int
    """Re-plans it took (always 0 for random shooting)."""
    top_k_action: Tensor | None = None
    """Mean first action of the k best sequences considered, shape [A] (``top-k`` label; None
    from a planner built without :class:`LabelSettings`)."""
    weighted_action: Tensor | None = None
    """Return-weighted mean first action of the sequences considered, shape [A] (``weighted``
    label)."""


@dataclass(frozen=True)
class LabelSettings:
    """How a planner summarises the sequences it considered into denoised labels."""

    top_k: int
    """k of the ``top-k`` label."""
    temperature: float
    """τ of the ``weighted`` label, in units of the returns' standard deviation."""


class Planner(Protocol):
    """A planner maps the current real state (shape [S]) to a :class:`Plan`."""

    generator: torch.Generator
    """Its random stream (its state is saved in a run's checkpoints)."""

    def plan(self, state: Tensor) -> Plan: ...


PlannerFactory = Callable[[NextStateModel, "Tensor", "Tensor"], Planner]
"""Makes the teacher's planner from the model's planning form and the action box
(``low[A]``, ``high[A]``, on the model's device); the caller binds its kind, constants, reward
and random stream."""
