"""The methods as chains of stages, each turned into rows of the ``curves`` and ``episodes`` tables.

    rs-planner, eff-planner   teacher
    trpo                      learner
    mbmf, mbtrpo              teacher -> behaviour cloning -> (critic pre-training) -> learner

Sample counting is honest: ``real_samples`` of every row counts all real environment steps the
method has cost so far — random pretraining data, planner steps and TRPO steps — while
``learner_samples`` keeps TRPO's own counter. Evaluation episodes are not counted (they do not
train anything).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch

from mbtrpo.config import LEARNER_METHODS, PLANNER_OF_METHOD, ExperimentConfig
from mbtrpo.learner import (
    Evaluation,
    build_trpo,
    discounted_returns,
    pretrain_critic,
    train,
    warm_start,
)
from mbtrpo.tasks.base import Task
from mbtrpo.teacher import EpochMetrics, TeacherResult, run_teacher
from mbtrpo.transfer import clone_behaviour

Row = dict[str, Any]


@dataclass
class Progress:
    """Optional callbacks for long runs (the CLI's progress bar)."""

    on_epoch: Callable[[EpochMetrics], None] | None = None
    on_evaluation: Callable[[Evaluation], None] | None = None


@dataclass
class MethodRows:
    """What a method produced, as table rows (``run_id`` is added by the store)."""

    curves: list[Row] = field(default_factory=list)
    episodes: list[Row] = field(default_factory=list)


def teacher_rows(result: TeacherResult, rows: MethodRows) -> None:
    """The teacher's pretraining row, one row per epoch, one per finished episode."""
    rows.curves.append(
        {
            "stage": "pretrain",
            "step": 0,
            "real_samples": result.pretrain_samples,
            "model_loss": result.pretrain.final_loss,
        }
    )
    for metrics in result.epochs:
        row = dataclasses.asdict(metrics)
        row["step"] = row.pop("epoch")
        rows.curves.append({"stage": "teacher", **row})
    for episode in result.episodes:
        row = dataclasses.asdict(episode)
        row["episode"] = row.pop("index")
        rows.episodes.append({"stage": "teacher", **row})


def transfer_samples(task: Task, config: ExperimentConfig, available: int) -> int:
    """How many of the planner's most recent transitions are cloned."""
    wanted = (
        config.transfer.samples if config.transfer.samples is not None else task.transfer_samples
    )
    return min(wanted, available)


def run_method(
    task: Task, config: ExperimentConfig, progress: Progress | None = None
) -> MethodRows:
    """Run every stage of ``config.method`` on ``task`` and return the rows."""
    progress = progress or Progress()
    rows = MethodRows()
    if PLANNER_OF_METHOD[config.method] is None:
        teacher = None
    else:
        teacher = run_teacher(task, config, on_epoch=progress.on_epoch)
        teacher_rows(teacher, rows)
    if config.method not in LEARNER_METHODS:
        return rows

    learner = config.learner
    seed = config.seed
    teacher_samples = 0 if teacher is None else teacher.pretrain_samples + len(teacher.planner_data)
    if teacher is None:
        model = build_trpo(task, learner, seed, learner.log_std_init)
    else:
        count = transfer_samples(task, config, len(teacher.planner_data))
        states = teacher.planner_data.states[-count:]
        cloned = clone_behaviour(
            states,
            teacher.planner_data.actions[-count:],
            learner.net_arch,
            config.transfer,
            torch.Generator().manual_seed(seed + 4),
            normalise_states=learner.normalize_observations,
        )
        for epoch in cloned.history:
            rows.curves.append(
                {
                    "stage": "bc",
                    "step": epoch.epoch,
                    "real_samples": teacher_samples,
                    "bc_train_loss": epoch.train_loss,
                    "bc_validation_loss": epoch.validation_loss,
                }
            )
        model = build_trpo(task, learner, seed, config.transfer.log_std)
        warm_start(model, cloned)
        if learner.critic_pretraining and learner.critic_pretrain_epochs > 0:
            returns = discounted_returns(
                teacher.planner_rewards, teacher.planner_episode_ends, learner.gamma
            )[-count:]
            losses = pretrain_critic(
                model,
                states,
                returns,
                learner.critic_pretrain_epochs,
                learner.batch_size,
                learner.learning_rate,
                torch.Generator().manual_seed(seed + 5),
            )
            for critic_epoch, loss in enumerate(losses, start=1):
                rows.curves.append(
                    {
                        "stage": "critic",
                        "step": critic_epoch,
                        "real_samples": teacher_samples,
                        "critic_loss": loss,
                    }
                )

    result = train(model, task, learner, seed, on_evaluation=progress.on_evaluation)
    for index, evaluation in enumerate(result.evaluations):
        rows.curves.append(
            {
                "stage": "learner",
                "step": index,
                "real_samples": teacher_samples + evaluation.learner_samples,
                "learner_samples": evaluation.learner_samples,
                "eval_return_mean": evaluation.return_mean,
                "eval_return_std": evaluation.return_std,
                "eval_episodes": evaluation.episodes,
                "wall_time_s": evaluation.wall_time_s,
            }
        )
    for index, episode in enumerate(result.episodes):
        rows.episodes.append(
            {
                "stage": "learner",
                "episode": index,
                "real_samples": teacher_samples + episode.learner_samples,
                "episode_return": episode.episode_return,
                "length": episode.length,
            }
        )
    env = model.get_env()
    if env is not None:
        env.close()
    return rows
