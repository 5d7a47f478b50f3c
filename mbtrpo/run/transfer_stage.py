"""The transfer stage of ``mbmf`` and ``mbtrpo``: the teacher's knowledge into TRPO's first policy.

    D_RL (states, labels) ──► behaviour cloning ──► (DAgger) ──► warm-started TRPO
                                                                  ├─► what the clone inherited
                                                                  └─► (critic pre-training)

The labels are the executed actions or the planner's denoised ones (``transfer.labels``); the
clone is measured as TRPO sees it, before its first update (:mod:`mbtrpo.core.inheritance`).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from sb3_contrib import TRPO
from torch import Tensor

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.core.dagger import run_dagger
from mbtrpo.core.inheritance import measure_clone, teacher_behaviours
from mbtrpo.core.learner import build_trpo, discounted_returns, pretrain_critic, warm_start
from mbtrpo.core.teacher import TeacherResult
from mbtrpo.core.transfer import ClonedPolicy, clone_behaviour
from mbtrpo.results.records import CurveRow, Stage
from mbtrpo.run.method_rows import MethodRows, clone_rows, dagger_rows
from mbtrpo.run.seeds import Seeds
from mbtrpo.tasks.base import Task
from mbtrpo.types import Planner


def transfer_samples(task: Task, config: ExperimentConfig, available: int) -> int:
    """How many of the planner's most recent transitions are cloned."""
    wanted = (
        config.transfer.samples if config.transfer.samples is not None else task.transfer_samples
    )
    return min(wanted, available)


def cloned_labels(teacher: TeacherResult, labels: str) -> Tensor:
    """The label of each of D_RL's states, [N, A]: the executed actions or the planner's
    recorded denoised labels (``transfer.labels``)."""
    if labels == "executed":
        return teacher.planner_data.actions
    if labels not in teacher.planner_labels:
        raise ValueError(f"the teacher's planner recorded no {labels!r} labels")
    return teacher.planner_labels[labels]


def cloned_pairs(
    task: Task, config: ExperimentConfig, teacher: TeacherResult
) -> tuple[Tensor, Tensor]:
    """The (states [N, S], labels [N, A]) that are cloned: the planner's most recent
    ``transfer.samples`` transitions, and of those, with ``transfer.behaviour_filter``, only
    the transitions of the teacher's finished episodes whose behaviour measures equal the
    filter's (ValueError when none does)."""
    transfer = config.transfer
    count = transfer_samples(task, config, len(teacher.planner_data))
    states = teacher.planner_data.states[-count:]
    labels = cloned_labels(teacher, transfer.labels)[-count:]
    wanted = transfer.behaviour_filter
    if wanted is None:
        return states, labels
    keep = torch.zeros(len(teacher.planner_data), dtype=torch.bool)
    for record, behaviour in zip(teacher.episodes, teacher_behaviours(task, teacher), strict=True):
        if behaviour is not None and all(behaviour.get(k) == v for k, v in wanted.items()):
            stop = record.real_samples - teacher.pretrain_samples
            keep[max(0, stop - record.length) : stop] = True
    keep = keep[-count:]
    if not bool(keep.any()):
        raise ValueError(
            f"transfer.behaviour_filter {wanted}: no finished teacher episode among the cloned "
            "transitions has that behaviour"
        )
    return states[keep], labels[keep]


def clone_and_dagger(
    task: Task,
    config: ExperimentConfig,
    teacher: TeacherResult,
    seeds: Seeds,
    rows: MethodRows,
    labelling_planner: Callable[[], Planner],
    device: torch.device,
) -> tuple[ClonedPolicy, int]:
    """Behaviour cloning of the planner's latest transitions, then DAgger when asked (with the
    planner ``labelling_planner()`` builds, planning on ``device``); its curves and the DAgger
    rollouts go to ``rows``. Returns the clone and the real samples spent so far (DAgger's
    rollouts included)."""
    learner, transfer = config.learner, config.transfer
    spent = teacher.pretrain_samples + len(teacher.planner_data)
    states, labels = cloned_pairs(task, config, teacher)
    cloned: ClonedPolicy = clone_behaviour(
        states,
        labels,
        learner.net_arch,
        transfer,
        torch.Generator().manual_seed(seeds.cloning),
        normalise_states=learner.normalize_observations,
    )
    for epoch in cloned.history:
        rows.curves.append(
            CurveRow(
                Stage.BC,
                step=epoch.epoch,
                real_samples=spent,
                bc_train_loss=epoch.train_loss,
                bc_validation_loss=epoch.validation_loss,
            )
        )
    if transfer.dagger_iterations == 0:
        return cloned, spent
    dagger = run_dagger(
        cloned,
        states,
        labels,
        labelling_planner(),
        task,
        transfer,
        learner.net_arch,
        learner.normalize_observations,
        seeds.dagger,
        device,
        seeds.cloning,
    )
    dagger_rows(dagger, spent, rows)
    return dagger.cloned, spent + dagger.real_samples


def warm_started_trpo(
    task: Task,
    config: ExperimentConfig,
    teacher: TeacherResult,
    seeds: Seeds,
    rows: MethodRows,
    labelling_planner: Callable[[], Planner],
    device: torch.device,
) -> tuple[TRPO, int]:
    """Clone the planner's latest transitions (then DAgger, when asked), warm-start TRPO from
    the clone, measure what the clone inherited and (when asked) pre-train TRPO's critic; the
    curves go to ``rows``. ``labelling_planner`` builds DAgger's labelling planner (called only
    when DAgger runs); ``device`` is where it plans. Returns TRPO and the real samples spent
    before it."""
    learner = config.learner
    cloned, spent = clone_and_dagger(task, config, teacher, seeds, rows, labelling_planner, device)
    count = transfer_samples(task, config, len(teacher.planner_data))
    states = teacher.planner_data.states[-count:]
    rows.trained.cloned = cloned
    model = build_trpo(task, learner, seeds.learner, config.transfer.log_std)
    warm_start(model, cloned, config.transfer.observation_statistics)
    measure = measure_clone(
        model, task, teacher, seeds.teacher_environment, learner.eval_episodes, seeds.evaluation
    )
    clone_rows(measure, cloned, spent, rows)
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
            torch.Generator().manual_seed(seeds.critic),
        )
        for critic_epoch, loss in enumerate(losses, start=1):
            rows.curves.append(
                CurveRow(Stage.CRITIC, step=critic_epoch, real_samples=spent, critic_loss=loss)
            )
    return model, spent
