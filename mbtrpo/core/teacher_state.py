"""The teacher's records and running state: what an epoch adds to and a checkpoint keeps.

:class:`EpochMetrics` and :class:`EpisodeRecord` are the rows the teacher reports;
:class:`TeacherLoop` is everything its epochs accumulate, and :func:`teacher_checkpoint` /
:func:`restored_loop` turn it (with the model, its optimiser and the random streams) into plain
values and back (:mod:`mbtrpo.core.checkpoint`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from mbtrpo.core.checkpoint import (
    EpisodeRecorder,
    ResumeError,
    State,
    generator_state,
    global_random_state,
    set_generator_state,
)
from mbtrpo.core.data import Transitions
from mbtrpo.core.dynamics import FitResult
from mbtrpo.types import Planner


@dataclass(frozen=True)
class EpochMetrics:
    """What one planning epoch did (one row of the ``curves`` table, stage ``teacher``)."""

    epoch: int
    """1-based epoch number."""
    real_samples: int
    """Real environment steps so far, D_rand included."""
    reward: float
    """Sum of the real rewards of this epoch's steps."""
    collisions: int
    """Real steps with a collision (Pothole: wall contact or pothole entry)."""
    goals: int
    """Episodes that reached the goal and ended in this epoch."""
    steps_to_goal_mean: float
    """Mean length (steps) of those episodes; NaN when there were none."""
    replans: int
    """Re-plans summed over the epoch's steps."""
    effective_fraction: float
    """Fraction of executed actions whose predicted reward was > 0 (Equation 5 met)."""
    model_error: float
    """Mean next-state prediction error (state units) on this epoch's real transitions, measured
    before fine-tuning on them: how well the model knew what the planner ran into."""
    model_loss: float
    """Final training loss of the fine-tuning after this epoch (normalised MSE)."""
    wall_time_s: float
    """Seconds of wall time for the epoch: planning, stepping and fine-tuning."""


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished real episode of the teacher (one row of the ``episodes`` table)."""

    index: int
    epoch: int
    real_samples: int
    """Real environment steps (D_rand included) when the episode ended."""
    episode_return: float
    length: int
    reached_goal: bool
    collisions: int
    truncated: bool


@dataclass
class EpochSteps:
    """The real steps of one epoch, in order."""

    states: list[np.ndarray[Any, Any]] = field(default_factory=list)
    actions: list[np.ndarray[Any, Any]] = field(default_factory=list)
    next_states: list[np.ndarray[Any, Any]] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    ended: list[bool] = field(default_factory=list)
    """The step ended its episode (terminated or truncated)."""
    truncated: list[bool] = field(default_factory=list)
    """The step ended its episode by the time limit only."""
    replans: list[int] = field(default_factory=list)
    effective: int = 0
    """Executed actions whose predicted reward was > 0."""
    labels: dict[str, list[np.ndarray[Any, Any]]] = field(default_factory=dict)
    """The planner's denoised labels of each step's state, by label (``top-k``, ``weighted``;
    empty when the planner records none)."""

    def transitions(self) -> Transitions:
        return Transitions.from_arrays(self.states, self.actions, self.next_states)

    def label_tensors(self) -> dict[str, torch.Tensor]:
        """The epoch's labels as float32 tensors [steps, A], by label."""
        return {
            name: torch.as_tensor(np.asarray(values), dtype=torch.float32)
            for name, values in self.labels.items()
        }


@dataclass
class EpisodeBook:
    """Episode bookkeeping across epochs: episodes run on over epoch boundaries."""

    episodes: list[EpisodeRecord] = field(default_factory=list)
    index: int = 0
    episode_return: float = 0.0
    length: int = 0
    collisions: int = 0

    def record(
        self,
        epoch: int,
        steps: EpochSteps,
        collided: np.ndarray[Any, np.dtype[np.bool_]],
        reached: np.ndarray[Any, np.dtype[np.bool_]],
        real_samples_before: int,
    ) -> list[int]:
        """Add an epoch's steps; returns the lengths of the episodes that reached the goal."""
        goal_lengths = []
        for step, ended in enumerate(steps.ended):
            self.episode_return += steps.rewards[step]
            self.length += 1
            self.collisions += int(collided[step])
            if not ended:
                continue
            reached_goal = bool(reached[step])
            self.episodes.append(
                EpisodeRecord(
                    index=self.index,
                    epoch=epoch,
                    real_samples=real_samples_before + step + 1,
                    episode_return=self.episode_return,
                    length=self.length,
                    reached_goal=reached_goal,
                    collisions=self.collisions,
                    truncated=steps.truncated[step],
                )
            )
            if reached_goal:
                goal_lengths.append(self.length)
            self.index += 1
            self.episode_return, self.length, self.collisions = 0.0, 0, 0
        return goal_lengths


@dataclass
class TeacherLoop:
    """The epochs' running state: what an epoch adds to and what a checkpoint keeps."""

    random_data: Transitions
    pretrain: FitResult
    planner_data: Transitions
    rewards: list[float] = field(default_factory=list)
    ends: list[bool] = field(default_factory=list)
    epochs: list[EpochMetrics] = field(default_factory=list)
    book: EpisodeBook = field(default_factory=EpisodeBook)
    replans_per_step: list[int] = field(default_factory=list)
    labels: dict[str, torch.Tensor] = field(default_factory=dict)
    """The planner's denoised labels of D_RL's states, by label, each [N, A]."""

    def add_labels(self, labels: dict[str, torch.Tensor]) -> None:
        """Append an epoch's labels (:meth:`EpochSteps.label_tensors`)."""
        for name, values in labels.items():
            before = self.labels.get(name)
            self.labels[name] = values if before is None else torch.cat((before, values))

    @property
    def real_samples(self) -> int:
        return len(self.random_data) + len(self.planner_data)


def teacher_checkpoint(
    loop: TeacherLoop,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    training_stream: torch.Generator,
    planner: Planner,
    env: EpisodeRecorder,
) -> State:
    """The teacher after an epoch, as plain values: the loop, the model with its Adam state and
    training stream, the planner's stream, the environment's episode and the global streams."""
    return {
        "random_data": dataclasses.asdict(loop.random_data),
        "pretrain": dataclasses.asdict(loop.pretrain),
        "planner_data": dataclasses.asdict(loop.planner_data),
        "rewards": loop.rewards,
        "ends": loop.ends,
        "epochs": [dataclasses.asdict(m) for m in loop.epochs],
        "episodes": [dataclasses.asdict(e) for e in loop.book.episodes],
        "open_episode": [loop.book.index, loop.book.episode_return, loop.book.length],
        "open_collisions": loop.book.collisions,
        "replans_per_step": loop.replans_per_step,
        "labels": dict(loop.labels),
        "network": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "training_stream": generator_state(training_stream),
        "planner_stream": generator_state(planner.generator),
        "environment": env.snapshot(),
        "global_streams": global_random_state(),
    }


def restored_loop(
    state: State,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    training_stream: torch.Generator,
) -> TeacherLoop:
    """The loop of a :func:`teacher_checkpoint`; the model's weights and statistics, its Adam
    state and its training stream are set from it (the planner's stream, the environment and
    the global streams are the caller's: they exist only once the planner does)."""
    if "labels" not in state:  # written before the planner recorded labels
        raise ResumeError("the checkpoint has no planner labels")
    model.load_state_dict(state["network"])
    optimizer.load_state_dict(state["optimizer"])
    set_generator_state(training_stream, state["training_stream"])
    index, episode_return, length = state["open_episode"]
    book = EpisodeBook(
        [EpisodeRecord(**e) for e in state["episodes"]],
        index,
        episode_return,
        length,
        state["open_collisions"],
    )
    return TeacherLoop(
        Transitions(**state["random_data"]),
        FitResult(**state["pretrain"]),
        Transitions(**state["planner_data"]),
        list(state["rewards"]),
        list(state["ends"]),
        [EpochMetrics(**m) for m in state["epochs"]],
        book,
        list(state["replans_per_step"]),
        dict(state["labels"]),
    )
