"""DAgger after behaviour cloning, as Nagabandi et al.'s MB-MF imitates its MPC teacher.

    clone ──► acts in the real environment (its mean action, plus optional noise)
      ▲            │ every state it visits
      │            ▼
      └── refit ◄── the teacher's planner labels it; the pairs join the cloned ones

Each iteration plays ``dagger_rollouts`` whole episodes with the current clone, asks the
teacher's planner (its final dynamics model, the same constants) for the label of every visited
state, appends those (state, label) pairs to the cloned ones and fits the clone again
(:func:`~mbtrpo.core.transfer.clone_behaviour`, from the same initial weights, so that the
result depends on the data alone). The rollouts are real environment steps: the caller counts
them in every sample axis. Deterministic per seeds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor

from mbtrpo.config.sections import TransferConfig
from mbtrpo.core.inheritance import PlayedEpisode, play_episode
from mbtrpo.core.teacher import box_bounds
from mbtrpo.core.transfer import ClonedPolicy, clone_behaviour
from mbtrpo.tasks.base import Task
from mbtrpo.types import Plan, Planner

LABELS: dict[str, Callable[[Plan], Tensor | None]] = {
    "executed": lambda plan: plan.action,
    "top-k": lambda plan: plan.top_k_action,
    "weighted": lambda plan: plan.weighted_action,
}
"""How a :class:`Plan` gives each kind of label (``transfer.labels``)."""


def plan_label(plan: Plan, labels: str) -> Tensor:
    """The ``labels`` label of ``plan`` (ValueError when the planner recorded none)."""
    label = LABELS[labels](plan)
    if label is None:
        raise ValueError(f"the planner records no {labels!r} labels")
    return label


@dataclass(frozen=True)
class DaggerIteration:
    """One DAgger iteration: the clone's rollouts, and the fit after their pairs joined."""

    iteration: int
    """1-based."""
    rollouts: list[PlayedEpisode]
    """The clone's episodes (before the refit)."""
    real_samples: int
    """Real steps of DAgger so far (all iterations up to this one)."""
    pairs: int
    """Cloned pairs after this iteration's joined."""
    cloned: ClonedPolicy
    """The refitted clone."""


@dataclass
class DaggerResult:
    cloned: ClonedPolicy
    """The final clone."""
    iterations: list[DaggerIteration] = field(default_factory=list)

    @property
    def real_samples(self) -> int:
        return self.iterations[-1].real_samples if self.iterations else 0


def _clone_policy(
    cloned: ClonedPolicy,
    low: np.ndarray[Any, Any],
    high: np.ndarray[Any, Any],
    noise: float,
    generator: np.random.Generator,
) -> Callable[[np.ndarray[Any, Any]], np.ndarray[Any, Any]]:
    """The clone's mean action (plus N(0, noise²) per dimension), clipped to the action box."""

    def act(observation: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        state = torch.as_tensor(observation, dtype=torch.float32)[None]
        with torch.inference_mode():
            mean = cloned.policy(cloned.statistics.normalise(state))[0].numpy()
        if noise > 0:
            mean = mean + noise * generator.standard_normal(mean.shape)
        action: np.ndarray[Any, Any] = np.clip(mean, low, high).astype(np.float32)
        return action

    return act


def run_dagger(
    cloned: ClonedPolicy,
    states: Tensor,
    labels: Tensor,
    planner: Planner,
    task: Task,
    config: TransferConfig,
    hidden_sizes: tuple[int, ...],
    normalise_states: bool,
    seed: int,
    planner_device: torch.device,
    cloning_seed: int,
) -> DaggerResult:
    """``config.dagger_iterations`` iterations of DAgger from ``cloned`` (fitted to
    ``states[N, S]`` and ``labels[N, A]``).

    Episode r of iteration i starts from ``reset(seed=seed + r + i * rollouts)``; the action
    noise is drawn from a numpy generator seeded ``seed``. Each refit uses a generator seeded
    ``cloning_seed``, as the first fit did. ``planner`` labels with ``config.labels``."""
    result = DaggerResult(cloned)
    env = task.make_env()
    low_bound, high_bound = box_bounds(env)
    low, high = low_bound.numpy(), high_bound.numpy()
    noise = np.random.default_rng(seed)
    epochs = config.dagger_epochs if config.dagger_epochs is not None else config.epochs
    all_states, all_labels = [states], [labels]
    spent = 0
    try:
        for iteration in range(1, config.dagger_iterations + 1):
            act = _clone_policy(result.cloned, low, high, config.dagger_action_noise, noise)
            rollouts = []
            for rollout in range(config.dagger_rollouts):
                reset_seed = seed + rollout + (iteration - 1) * config.dagger_rollouts
                observation, _ = env.reset(seed=reset_seed)
                rollouts.append(play_episode(act, env, observation, task))
            visited = torch.as_tensor(
                np.concatenate([episode.states for episode in rollouts]), dtype=torch.float32
            )
            spent += int(visited.shape[0])
            new_labels = torch.stack(
                [
                    plan_label(planner.plan(state.to(planner_device)), config.labels).cpu()
                    for state in visited
                ]
            ).float()
            all_states.append(visited)
            all_labels.append(new_labels)
            refit = clone_behaviour(
                torch.cat(all_states),
                torch.cat(all_labels),
                hidden_sizes,
                config,
                torch.Generator().manual_seed(cloning_seed),
                normalise_states=normalise_states,
                epochs=epochs,
            )
            result.cloned = refit
            result.iterations.append(
                DaggerIteration(iteration, rollouts, spent, refit.samples, refit)
            )
    finally:
        env.close()
    return result
