"""What a clone inherited from its teacher (DESIGN §8): its return beside the teacher's, from the
teacher's own start states, and how it behaves.

    teacher episode j ─ start state s_j ─► the teacher's return R_j (recorded while it taught)
                                     └──► the clone, from s_j over the same horizon: G_j

The **retention** is mean G / mean R over the teacher's last episodes (those whose transitions
were cloned), once with the clone's mean action (deterministic) and once with actions drawn
from its Gaussian (stochastic). The clone is played as TRPO sees it: the warm-started TRPO
policy and its observation normaliser, so that what is measured is what TRPO starts from.

The teacher's episode j starts from the j-th reset after its environment's seeded reset. An
environment that draws random numbers only when it resets (MuJoCo's and Pothole's do) starts
from the same state again after ``reset(seed)`` and j more resets, whatever was stepped in
between: that is how the clone is put where the teacher was (``tests/test_inheritance.py``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from mbtrpo.core.teacher import TeacherResult
from mbtrpo.tasks.base import Task, episode_behaviour

Policy = Callable[[np.ndarray[Any, Any]], np.ndarray[Any, Any]]
"""``policy(observation[S]) -> action[A]``: how an episode's actions are chosen."""


@dataclass(frozen=True)
class PlayedEpisode:
    """One episode played by a policy: its return, length and the task's behaviour measures."""

    episode_return: float
    length: int
    behaviour: dict[str, float] | None
    """:func:`~mbtrpo.tasks.base.episode_behaviour` of its transitions (None: no hook)."""
    states: np.ndarray[Any, Any]
    """The states the policy acted in, [length, S] (DAgger labels them)."""
    reached_goal: bool | None = None
    """Whether its last step reached the goal (the task's goal predicate; None: no goal)."""

    def behaviour_json(self) -> str | None:
        """The behaviour as the ``behaviour`` column holds it."""
        return behaviour_json(self.behaviour)


def behaviour_json(behaviour: dict[str, float] | None) -> str | None:
    """A behaviour mapping as JSON text (NaN as null), or None."""
    if behaviour is None:
        return None
    return json.dumps({k: (v if math.isfinite(v) else None) for k, v in behaviour.items()})


def play_episode(
    policy: Policy, env: gym.Env[Any, Any], observation: Any, task: Task | None
) -> PlayedEpisode:
    """Play ``policy`` in ``env`` from ``observation`` (just returned by a reset) to the end of
    the episode (termination or the time limit); ``task`` gives its behaviour measures (None:
    none measured)."""
    states, actions, next_states = [], [], []
    total, done = 0.0, False
    while not done:
        action = policy(np.asarray(observation))
        next_observation, reward, terminated, truncated, _ = env.step(action)
        states.append(np.asarray(observation, dtype=np.float32))
        actions.append(np.asarray(action, dtype=np.float32))
        next_states.append(np.asarray(next_observation, dtype=np.float32))
        total += float(reward)
        done = terminated or truncated
        observation = next_observation
    behaviour, reached_goal = None, None
    if task is not None:
        tensors = [torch.as_tensor(np.asarray(x)) for x in (states, actions, next_states)]
        behaviour = episode_behaviour(task, *tensors)
        if task.goal is not None:  # the task's own predicate, on the episode's last step
            with torch.inference_mode():
                reached_goal = bool(task.goal(*(t[-1:] for t in tensors))[0])
    return PlayedEpisode(total, len(states), behaviour, np.asarray(states), reached_goal)


def model_policy(model: BaseAlgorithm, deterministic: bool) -> Policy:
    """``model``'s policy on raw observations (through its observation normaliser, if any)."""
    from mbtrpo.core.learner import normalise_for

    def act(observation: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        action, _ = model.predict(
            normalise_for(model, observation[None]), deterministic=deterministic
        )
        result: np.ndarray[Any, Any] = action[0]
        return result

    return act


def reset_to_teacher_start(env: gym.Env[Any, Any], seed: int, episode: int) -> Any:
    """``env`` reset to where the teacher's episode ``episode`` (0-based) started: its
    environment's seeded reset, then ``episode`` more resets. Returns the observation."""
    observation, _ = env.reset(seed=seed)
    for _ in range(episode):
        observation, _ = env.reset()
    return observation


@dataclass(frozen=True)
class CloneEpisode:
    """The clone's episode from one teacher episode's start state, under one protocol."""

    teacher_episode: int | None
    """The teacher episode it started from (None: no teacher episode finished; a seeded reset)."""
    protocol: str
    """``deterministic`` or ``stochastic``."""
    played: PlayedEpisode


@dataclass(frozen=True)
class CloneMeasure:
    """What the clone inherited, as one ``clone`` curve row and its episodes."""

    teacher_return_mean: float
    """Mean return of the teacher's episodes the clone started from (NaN: none)."""
    return_mean: float
    return_std: float
    stochastic_return_mean: float
    stochastic_return_std: float
    episodes: list[CloneEpisode]

    @property
    def retention(self) -> float:
        return retention(self.return_mean, self.teacher_return_mean)

    @property
    def stochastic_retention(self) -> float:
        return retention(self.stochastic_return_mean, self.teacher_return_mean)


def retention(clone_return: float, teacher_return: float) -> float:
    """clone / teacher, NaN where the teacher's return is not positive (no share to keep)."""
    if not math.isfinite(teacher_return) or teacher_return <= 0:
        return math.nan
    return clone_return / teacher_return


def mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation of returns (std NaN for one value; both NaN for
    none)."""
    if not values:
        return math.nan, math.nan
    std = float(np.std(values, ddof=1)) if len(values) > 1 else math.nan
    return float(np.mean(values)), std


def measure_clone(
    model: BaseAlgorithm,
    task: Task,
    teacher: TeacherResult,
    teacher_seed: int,
    episodes: int,
    seed: int,
) -> CloneMeasure:
    """Play the warm-started ``model`` from the start states of the teacher's last ``episodes``
    recorded episodes (its environment was first reset with ``teacher_seed``), once with the
    mean action and once with drawn actions (torch's stream seeded ``seed + i`` inside a fork,
    so that training later draws what it would have drawn without this).

    Where the teacher finished no episode, the clone plays ``episodes`` episodes from resets
    seeded ``seed + i`` and the teacher's return is NaN."""
    from mbtrpo.core.learner import seeded_torch

    chosen = teacher.episodes[-episodes:] if episodes > 0 else []
    env = task.make_env()
    played: list[CloneEpisode] = []
    try:
        starts: list[tuple[int | None, int]] = (
            [(record.index, i) for i, record in enumerate(chosen)]
            if chosen
            else [(None, i) for i in range(episodes)]
        )
        for teacher_episode, i in starts:
            for protocol in ("deterministic", "stochastic"):
                if teacher_episode is None:
                    observation, _ = env.reset(seed=seed + i)
                else:
                    observation = reset_to_teacher_start(env, teacher_seed, teacher_episode)
                deterministic = protocol == "deterministic"
                if deterministic:
                    outcome = play_episode(model_policy(model, True), env, observation, task)
                else:
                    with seeded_torch(seed + i):
                        outcome = play_episode(model_policy(model, False), env, observation, task)
                played.append(CloneEpisode(teacher_episode, protocol, outcome))
    finally:
        env.close()
    teacher_mean = (
        float(np.mean([record.episode_return for record in chosen])) if chosen else math.nan
    )
    by_protocol = {
        protocol: [e.played.episode_return for e in played if e.protocol == protocol]
        for protocol in ("deterministic", "stochastic")
    }
    mean, std = mean_std(by_protocol["deterministic"])
    drawn_mean, drawn_std = mean_std(by_protocol["stochastic"])
    return CloneMeasure(teacher_mean, mean, std, drawn_mean, drawn_std, played)


def teacher_behaviours(task: Task, teacher: TeacherResult) -> list[dict[str, float] | None]:
    """The behaviour measures of each recorded teacher episode, from its transitions in D_RL
    (episode k ended at D_RL index ``real_samples − pretrain_samples``)."""
    data = teacher.planner_data
    found: list[dict[str, float] | None] = []
    for record in teacher.episodes:
        stop = record.real_samples - teacher.pretrain_samples
        start = stop - record.length
        if start < 0:  # an episode begun before the data kept (never, but never mis-sliced)
            found.append(None)
            continue
        found.append(
            episode_behaviour(
                task,
                data.states[start:stop],
                data.actions[start:stop],
                data.next_states[start:stop],
            )
        )
    return found
