"""The model-based teacher: pretrain on D_rand, then epochs of real MPC steps with fine-tuning.

    D_rand ──► fit f_θ ──► epoch 1: 512 real planner steps ──► fine-tune ──► epoch 2 ...

After every epoch the model is fine-tuned on D_rand ∪ D_RL (aggregation) or, for the paper's
ablation, on D_RL alone. Episodes run on across epoch boundaries; an episode belongs to the epoch
in which it ends, and one still running when the last epoch ends is not recorded.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mbtrpo.config import PLANNER_OF_METHOD, ExperimentConfig
from mbtrpo.data import Transitions, collect_random
from mbtrpo.devices import resolve_device
from mbtrpo.dynamics import DeltaDynamicsModel, FitResult, fit, prediction_error
from mbtrpo.planners import Planner, make_planner
from mbtrpo.planning_model import PlanningModel
from mbtrpo.tasks.base import Task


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
class TeacherResult:
    """Everything the teacher produced."""

    pretrain: FitResult
    pretrain_samples: int
    epochs: list[EpochMetrics]
    episodes: list[EpisodeRecord]
    random_data: Transitions
    planner_data: Transitions
    """D_RL: every real transition the planner executed, in order."""
    planner_rewards: torch.Tensor
    """Real reward of each transition of D_RL, shape [N]."""
    planner_episode_ends: torch.Tensor
    """Whether each transition of D_RL ended its episode (terminated or truncated), [N] bool."""
    model: DeltaDynamicsModel
    """The trained model (on the run's device)."""
    replans_per_step: list[int] = field(default_factory=list)


@dataclass
class _RunningEpisode:
    index: int = 0
    episode_return: float = 0.0
    length: int = 0
    collisions: int = 0


def _box_bounds(env: gym.Env[Any, Any]) -> tuple[torch.Tensor, torch.Tensor]:
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    low = torch.as_tensor(space.low, dtype=torch.float32)
    high = torch.as_tensor(space.high, dtype=torch.float32)
    return low, high


def run_teacher(
    task: Task,
    config: ExperimentConfig,
    on_epoch: Callable[[EpochMetrics], None] | None = None,
) -> TeacherResult:
    """Run the model-based teacher of ``config.method`` on ``task``; deterministic per seed.

    The planner is the method's teacher: random shooting for ``rs-planner`` and ``mbmf``,
    effective actions for ``eff-planner`` and ``mbtrpo``.
    """
    planner_method = PLANNER_OF_METHOD[config.method]
    if planner_method is None:
        raise ValueError(f"method {config.method!r} has no teacher")
    seed = config.seed
    device = resolve_device(config)
    env = task.make_env()
    state_dim = int(np.prod(env.observation_space.shape or ()))
    action_low, action_high = _box_bounds(env)

    pretrain_samples = config.teacher.pretrain_samples
    if pretrain_samples is None:
        pretrain_samples = task.pretrain_samples
    random_data = collect_random(env, pretrain_samples, seed)

    torch.manual_seed(seed)  # model initialisation
    model = DeltaDynamicsModel(state_dim, action_low.shape[0], config.dynamics.hidden_sizes)
    model.to(device)
    training_generator = torch.Generator().manual_seed(seed + 1)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.dynamics.learning_rate)
    if len(random_data) > 0:
        pretrain = fit(
            model,
            random_data,
            config.dynamics,
            config.dynamics.pretrain_epochs,
            training_generator,
            optimizer,
        )
    else:
        pretrain = FitResult(epochs=0, final_loss=math.nan)

    # The planners call the model's planning form, re-derived after every fit.
    planning_model = PlanningModel(model, config.dynamics.planning_precision)
    planner: Planner = make_planner(
        planner_method,
        planning_model,
        task.reward,
        action_low.to(device),
        action_high.to(device),
        config.random_shooting,
        config.effective_action,
        torch.Generator(device=device).manual_seed(seed + 2),
    )

    planner_data = Transitions.empty(state_dim, action_low.shape[0])
    all_rewards: list[float] = []
    all_ends: list[bool] = []
    epochs: list[EpochMetrics] = []
    episodes: list[EpisodeRecord] = []
    replans_per_step: list[int] = []
    running = _RunningEpisode()
    observation, _ = env.reset(seed=seed + 3)
    real_samples = len(random_data)

    for epoch in range(1, config.teacher.epochs + 1):
        started = time.perf_counter()
        states, actions, next_states, rewards = [], [], [], []
        endings: list[tuple[bool, bool]] = []  # per step: (episode ended, truncated)
        epoch_replans, effective = 0, 0
        for _ in range(config.teacher.steps_per_epoch):
            plan = planner.plan(torch.as_tensor(observation, dtype=torch.float32, device=device))
            action = plan.action.cpu().numpy()
            next_observation, reward, terminated, truncated, _ = env.step(action)
            states.append(observation)
            actions.append(action)
            next_states.append(next_observation)
            rewards.append(float(reward))
            endings.append((terminated or truncated, truncated and not terminated))
            epoch_replans += plan.replans
            effective += plan.first_reward > 0.0
            replans_per_step.append(plan.replans)
            if terminated or truncated:
                observation, _ = env.reset()
            else:
                observation = next_observation

        epoch_data = Transitions.from_arrays(states, actions, next_states)
        collided = _predicate(task.collision, epoch_data)
        reached = _predicate(task.goal, epoch_data)
        goals, goal_lengths = 0, []
        for step, (ended, was_truncated) in enumerate(endings):
            running.episode_return += rewards[step]
            running.length += 1
            running.collisions += int(collided[step])
            if ended:
                reached_goal = bool(reached[step])
                episodes.append(
                    EpisodeRecord(
                        index=running.index,
                        epoch=epoch,
                        real_samples=real_samples + step + 1,
                        episode_return=running.episode_return,
                        length=running.length,
                        reached_goal=reached_goal,
                        collisions=running.collisions,
                        truncated=was_truncated,
                    )
                )
                if reached_goal:
                    goals += 1
                    goal_lengths.append(running.length)
                running = _RunningEpisode(index=running.index + 1)

        all_rewards += rewards
        all_ends += [ended for ended, _ in endings]
        model_error = prediction_error(model, epoch_data)
        planner_data = planner_data.concat(epoch_data)
        real_samples += len(epoch_data)
        finetune_data = (
            random_data.concat(planner_data) if config.teacher.aggregation else planner_data
        )
        finetune = fit(
            model,
            finetune_data,
            config.dynamics,
            config.dynamics.finetune_epochs,
            training_generator,
            optimizer,
        )
        planning_model.refresh()
        metrics = EpochMetrics(
            epoch=epoch,
            real_samples=real_samples,
            reward=float(sum(rewards)),
            collisions=int(collided.sum()),
            goals=goals,
            steps_to_goal_mean=float(np.mean(goal_lengths)) if goal_lengths else math.nan,
            replans=epoch_replans,
            effective_fraction=effective / len(rewards),
            model_error=model_error,
            model_loss=finetune.final_loss,
            wall_time_s=time.perf_counter() - started,
        )
        epochs.append(metrics)
        if on_epoch is not None:
            on_epoch(metrics)

    env.close()
    return TeacherResult(
        pretrain=pretrain,
        pretrain_samples=len(random_data),
        epochs=epochs,
        episodes=episodes,
        random_data=random_data,
        planner_data=planner_data,
        planner_rewards=torch.tensor(all_rewards, dtype=torch.float32),
        planner_episode_ends=torch.tensor(all_ends, dtype=torch.bool),
        model=model,
        replans_per_step=replans_per_step,
    )


def _predicate(predicate: Any, data: Transitions) -> np.ndarray[Any, np.dtype[np.bool_]]:
    """Evaluate an optional batched task predicate on real transitions (all False if None)."""
    if predicate is None:
        return np.zeros(len(data), dtype=bool)
    with torch.inference_mode():
        values = predicate(data.states, data.actions, data.next_states)
    flags: np.ndarray[Any, np.dtype[np.bool_]] = values.numpy().astype(bool)
    return flags
