"""The methods as chains of stages, each turned into rows of the ``curves`` and ``episodes`` tables.

    rs-planner, eff-planner   teacher
    trpo                      learner
    mbmf, mbtrpo              teacher -> behaviour cloning -> (critic pre-training) -> learner

This module is the only one that translates an :class:`ExperimentConfig` into stage arguments:
the sections each stage needs, the resolved device, the planner factory and the named random
streams (:class:`Seeds`). The stages themselves never see the whole experiment.

Sample counting is honest: ``real_samples`` of every row counts all real environment steps the
method has cost so far — random pretraining data, planner steps and TRPO steps — while
``learner_samples`` keeps TRPO's own counter. Evaluation episodes are not counted (they do not
train anything).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from sb3_contrib import TRPO
from torch import Tensor

from mbtrpo.checkpoints import RunCheckpoints, resume_line
from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.method_table import PlannerKind
from mbtrpo.core.checkpoint import StageCheckpoints
from mbtrpo.core.dagger import run_dagger
from mbtrpo.core.devices import resolve_device
from mbtrpo.core.dynamics import DeltaDynamicsModel as DynamicsModel
from mbtrpo.core.inheritance import (
    CloneMeasure,
    behaviour_json,
    measure_clone,
    teacher_behaviours,
)
from mbtrpo.core.learner import (
    LearnerResult,
    build_trpo,
    discounted_returns,
    pretrain_critic,
    train,
    warm_start,
)
from mbtrpo.core.planners import EffectiveActionPlanner, RandomShootingPlanner
from mbtrpo.core.planning_model import (
    Measure,
    PlanningModel,
    Precision,
    PrecisionChoice,
    choose_precision,
    time_hidden_layers,
)
from mbtrpo.core.teacher import (
    TeacherResult,
    TeacherSeeds,
    box_bounds,
    run_teacher,
)
from mbtrpo.core.teacher_state import EpochMetrics
from mbtrpo.core.transfer import ClonedPolicy, clone_behaviour
from mbtrpo.progress import Progress
from mbtrpo.results.records import CurveRow, EpisodeRow, Stage
from mbtrpo.tasks.base import Task, make_task
from mbtrpo.types import LabelSettings, NextStateModel, Planner, PlannerFactory


@dataclass(frozen=True)
class Seeds:
    """Which random stream feeds what: every stream of a run derives from its one ``seed``.

    The offsets are part of the results (same seed, same curves), so they never change.
    """

    random_data: int
    """D_rand: the random policy's actions and its environment's first reset."""
    model_init: int
    """torch's global RNG right before the dynamics model is built (its initial weights)."""
    model_training: int
    """Shuffling and noise of every fit of the dynamics model."""
    planner: int
    """The planner's action sequences (a generator on the model's device)."""
    teacher_environment: int
    """First reset of the environment the planner acts in."""
    cloning: int
    """Behaviour cloning: the clone's initial weights, the validation split, the shuffling."""
    critic: int
    """Shuffling of critic pre-training."""
    learner: int
    """sb3's TRPO seed (its networks, sampling and environments: env i is reset with it + i)."""
    evaluation: int
    """Reset of the evaluation environment before each evaluation (and the clone's drawn
    actions when it is measured)."""
    dagger: int
    """DAgger: its rollouts' resets and action noise, and its labelling planner's sequences."""

    @staticmethod
    def of(seed: int) -> Seeds:
        return Seeds(
            random_data=seed,
            model_init=seed,
            model_training=seed + 1,
            planner=seed + 2,
            teacher_environment=seed + 3,
            cloning=seed + 4,
            critic=seed + 5,
            learner=seed,
            evaluation=seed + 10_000,
            dagger=seed + 6,
        )

    def teacher(self) -> TeacherSeeds:
        return TeacherSeeds(
            self.random_data, self.model_init, self.model_training, self.teacher_environment
        )


@dataclass
class TrainedObjects:
    """What a method trained (None where the method has no such stage), for its artefacts."""

    model: DynamicsModel | None = None
    cloned: ClonedPolicy | None = None
    trpo: TRPO | None = None


@dataclass
class MethodRows:
    """What a method produced: table rows (``run_id`` is added by the store) and what it
    trained."""

    curves: list[CurveRow] = field(default_factory=list)
    episodes: list[EpisodeRow] = field(default_factory=list)
    trained: TrainedObjects = field(default_factory=TrainedObjects)


def task_of(config: ExperimentConfig) -> Task:
    """The task of a run, built with its ``task_options``."""
    return make_task(config.task, config.task_options)


def device_of(config: ExperimentConfig) -> torch.device:
    """Where ``config``'s model trains and its planners run (:class:`ConfigError` if absent)."""
    return resolve_device(
        config.device,
        has_model=config.method_record.planner is not None,
        planning_precision=config.dynamics.planning_precision,
    )


def planning_precision_of(
    config: ExperimentConfig, device: torch.device, measure: Measure = time_hidden_layers
) -> PrecisionChoice | None:
    """The precision ``config``'s planners run in on ``device`` (None: the method has none).

    ``auto`` is resolved here (:func:`~mbtrpo.core.planning_model.choose_precision`), measured
    on the planner's first plan of a step: K sequences (random shooting: ``num_sequences``;
    effective actions: ``initial_sequences``) over its horizon.
    """
    kind = config.method_record.planner
    if kind is None:
        return None
    if kind is PlannerKind.RANDOM_SHOOTING:
        rows, horizon = config.random_shooting.num_sequences, config.random_shooting.horizon
    else:
        rows, horizon = config.effective_action.initial_sequences, config.effective_action.horizon
    return choose_precision(
        config.dynamics.planning_precision,
        device,
        config.dynamics.hidden_sizes,
        rows,
        horizon,
        measure,
    )


def with_precision(config: ExperimentConfig, precision: Precision) -> ExperimentConfig:
    """``config`` with ``dynamics.planning_precision`` set to a resolved ``precision`` (its run
    id may differ from ``config``'s: keep the original for the store)."""
    dynamics = config.dynamics.model_copy(update={"planning_precision": precision})
    return config.model_copy(update={"dynamics": dynamics})


def make_planner(
    kind: PlannerKind, config: ExperimentConfig, task: Task, seed: int, device: torch.device
) -> PlannerFactory:
    """The factory of the ``kind`` planner with ``config``'s constants and ``task``'s reward."""

    labels = LabelSettings(config.teacher.label_top_k, config.teacher.label_temperature)

    def build(model: NextStateModel, low: Tensor, high: Tensor) -> Planner:
        generator = torch.Generator(device=device).manual_seed(seed)
        if kind is PlannerKind.RANDOM_SHOOTING:
            return RandomShootingPlanner(
                model, task.reward, low, high, config.random_shooting, generator, labels
            )
        return EffectiveActionPlanner(
            model, task.reward, low, high, config.effective_action, generator, labels=labels
        )

    return build


def teacher_of(
    task: Task,
    config: ExperimentConfig,
    device: torch.device | None = None,
    on_epoch: Callable[[EpochMetrics], None] | None = None,
    on_pretrain_epoch: Callable[[int, float], None] | None = None,
    checkpoints: StageCheckpoints | None = None,
) -> TeacherResult:
    """Run ``config.method``'s teacher on ``task`` (the method must have one); ``device``
    defaults to :func:`device_of` ``config``; ``planning_precision: auto`` is resolved here
    unless the caller resolved it (:func:`planning_precision_of`, :func:`with_precision`).
    ``checkpoints``: see :func:`~mbtrpo.core.teacher.run_teacher`."""
    kind = config.method_record.planner
    if kind is None:
        raise ValueError(f"method {config.method!r} has no teacher")
    device = device if device is not None else device_of(config)
    if config.dynamics.planning_precision == "auto":
        choice = planning_precision_of(config, device)
        assert choice is not None
        config = with_precision(config, choice.precision)
    seeds = Seeds.of(config.seed)
    pretrain_samples = config.teacher.pretrain_samples
    if pretrain_samples is None:
        pretrain_samples = task.pretrain_samples
    return run_teacher(
        task,
        config.teacher,
        pretrain_samples,
        config.dynamics,
        make_planner(kind, config, task, seeds.planner, device),
        device,
        seeds.teacher(),
        on_epoch,
        on_pretrain_epoch,
        checkpoints,
    )


def teacher_rows(result: TeacherResult, task: Task) -> MethodRows:
    """The teacher's pretraining row, one row per epoch, one per finished episode (with the
    task's behaviour measures)."""
    rows = MethodRows()
    rows.curves.append(
        CurveRow(
            Stage.PRETRAIN,
            step=0,
            real_samples=result.pretrain_samples,
            model_loss=result.pretrain.final_loss,
        )
    )
    for m in result.epochs:
        rows.curves.append(
            CurveRow(
                Stage.TEACHER,
                step=m.epoch,
                real_samples=m.real_samples,
                reward=m.reward,
                collisions=m.collisions,
                goals=m.goals,
                steps_to_goal_mean=m.steps_to_goal_mean,
                replans=m.replans,
                effective_fraction=m.effective_fraction,
                model_error=m.model_error,
                model_loss=m.model_loss,
                wall_time_s=m.wall_time_s,
            )
        )
    for e, behaviour in zip(result.episodes, teacher_behaviours(task, result), strict=True):
        rows.episodes.append(
            EpisodeRow(
                Stage.TEACHER,
                episode=e.index,
                real_samples=e.real_samples,
                episode_return=e.episode_return,
                length=e.length,
                epoch=e.epoch,
                reached_goal=e.reached_goal,
                collisions=e.collisions,
                truncated=e.truncated,
                behaviour=behaviour_json(behaviour),
            )
        )
    return rows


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


def _labelling_planner(
    task: Task, config: ExperimentConfig, teacher: TeacherResult, seeds: Seeds, device: torch.device
) -> Planner:
    """The teacher's planner over its final model (its constants, a stream of its own), for
    DAgger's labels."""
    kind = config.method_record.planner
    assert kind is not None
    precision = config.dynamics.planning_precision
    if precision == "auto":
        choice = planning_precision_of(config, device)
        precision = choice.precision if choice is not None else "float32"
    env = task.make_env()
    low, high = box_bounds(env)
    env.close()
    factory = make_planner(kind, config, task, seeds.dagger, device)
    return factory(PlanningModel(teacher.model, precision), low.to(device), high.to(device))


def _cloned(
    task: Task,
    config: ExperimentConfig,
    teacher: TeacherResult,
    seeds: Seeds,
    rows: MethodRows,
    device: torch.device,
) -> tuple[ClonedPolicy, int]:
    """Behaviour cloning of the planner's latest transitions, then DAgger when asked; its
    curves and the DAgger rollouts go to ``rows``. Returns the clone and the real samples spent
    so far (DAgger's rollouts included)."""
    learner, transfer = config.learner, config.transfer
    spent = teacher.pretrain_samples + len(teacher.planner_data)
    count = transfer_samples(task, config, len(teacher.planner_data))
    states = teacher.planner_data.states[-count:]
    labels = cloned_labels(teacher, transfer.labels)[-count:]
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
        _labelling_planner(task, config, teacher, seeds, device),
        task,
        transfer,
        learner.net_arch,
        learner.normalize_observations,
        seeds.dagger,
        device,
        seeds.cloning,
    )
    episode_index = 0
    for iteration in dagger.iterations:
        last = iteration.cloned.history[-1] if iteration.cloned.history else None
        for played in iteration.rollouts:
            rows.episodes.append(
                EpisodeRow(
                    Stage.DAGGER,
                    episode=episode_index,
                    real_samples=spent + iteration.real_samples,
                    episode_return=played.episode_return,
                    length=played.length,
                    epoch=iteration.iteration,
                    behaviour=played.behaviour_json(),
                )
            )
            episode_index += 1
        returns = [played.episode_return for played in iteration.rollouts]
        rows.curves.append(
            CurveRow(
                Stage.DAGGER,
                step=iteration.iteration,
                real_samples=spent + iteration.real_samples,
                reward=float(np.mean(returns)),
                bc_train_loss=last.train_loss if last else None,
                bc_validation_loss=last.validation_loss if last else None,
                explained_variance=iteration.cloned.explained_variance,
                explained_variance_per_dim=json.dumps(
                    _finite_or_none(iteration.cloned.explained_variance_per_dim)
                ),
            )
        )
    return dagger.cloned, spent + dagger.real_samples


def _finite_or_none(values: list[float]) -> list[float | None]:
    return [v if math.isfinite(v) else None for v in values]


def clone_rows(measure: CloneMeasure, cloned: ClonedPolicy, spent: int, rows: MethodRows) -> None:
    """The ``clone`` curve row (retention, explained variance) and the clone's episodes."""
    rows.curves.append(
        CurveRow(
            Stage.CLONE,
            step=0,
            real_samples=spent,
            eval_return_mean=measure.return_mean,
            eval_return_std=measure.return_std,
            eval_episodes=sum(e.protocol == "deterministic" for e in measure.episodes),
            eval_stochastic_return_mean=measure.stochastic_return_mean,
            eval_stochastic_return_std=measure.stochastic_return_std,
            teacher_return_mean=measure.teacher_return_mean,
            retention=measure.retention,
            stochastic_retention=measure.stochastic_retention,
            explained_variance=cloned.explained_variance,
            explained_variance_per_dim=json.dumps(
                _finite_or_none(cloned.explained_variance_per_dim)
            ),
        )
    )
    for index, episode in enumerate(measure.episodes):
        rows.episodes.append(
            EpisodeRow(
                Stage.CLONE,
                episode=index,
                real_samples=spent,
                episode_return=episode.played.episode_return,
                length=episode.played.length,
                protocol=episode.protocol,
                teacher_episode=episode.teacher_episode,
                behaviour=episode.played.behaviour_json(),
            )
        )


def _warm_started_trpo(
    task: Task,
    config: ExperimentConfig,
    teacher: TeacherResult,
    seeds: Seeds,
    rows: MethodRows,
    device: torch.device,
) -> tuple[TRPO, int]:
    """Clone the planner's latest transitions (then DAgger, when asked), warm-start TRPO from
    the clone, measure what the clone inherited and (when asked) pre-train TRPO's critic; the
    curves go to ``rows``. Returns TRPO and the real samples spent before it."""
    learner = config.learner
    cloned, spent = _cloned(task, config, teacher, seeds, rows, device)
    count = transfer_samples(task, config, len(teacher.planner_data))
    states = teacher.planner_data.states[-count:]
    rows.trained.cloned = cloned
    model = build_trpo(task, learner, seeds.learner, config.transfer.log_std)
    warm_start(model, cloned)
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


def learner_rows(result: LearnerResult, spent: int, rows: MethodRows) -> None:
    """The learner's evaluations and training episodes; ``spent``: real samples before TRPO."""
    for index, evaluation in enumerate(result.evaluations):
        rows.curves.append(
            CurveRow(
                Stage.LEARNER,
                step=index,
                real_samples=evaluation.real_samples,  # spent + its learner samples
                learner_samples=evaluation.learner_samples,
                eval_return_mean=evaluation.return_mean,
                eval_return_std=evaluation.return_std,
                eval_episodes=evaluation.episodes,
                eval_stochastic_return_mean=evaluation.stochastic_return_mean,
                eval_stochastic_return_std=evaluation.stochastic_return_std,
                wall_time_s=evaluation.wall_time_s,
            )
        )
    for index, episode in enumerate(result.episodes):
        rows.episodes.append(
            EpisodeRow(
                Stage.LEARNER,
                episode=index,
                real_samples=spent + episode.learner_samples,
                episode_return=episode.episode_return,
                length=episode.length,
            )
        )
    played_index = 0
    for index, evaluation in enumerate(result.evaluations):
        for played in evaluation.played:
            rows.episodes.append(
                EpisodeRow(
                    Stage.EVALUATION,
                    episode=played_index,
                    real_samples=evaluation.real_samples,
                    episode_return=float(played["episode_return"]),
                    length=int(played["length"]),
                    protocol=str(played["protocol"]),
                    evaluation=index,
                    behaviour=played["behaviour"],
                )
            )
            played_index += 1


def run_method(
    task: Task,
    config: ExperimentConfig,
    device: torch.device,
    progress: Progress | None = None,
    checkpoints: RunCheckpoints | None = None,
) -> MethodRows:
    """Run every stage of ``config.method`` on ``task`` and return the rows.

    ``device`` is where the model trains and the planners run (:func:`device_of`); the TRPO
    learner always runs on the CPU. With ``checkpoints``, the teacher and the learner save
    their state as ``config.checkpoints`` says and continue from a saved one: the rows are the
    uninterrupted run's. Behaviour cloning and critic pre-training are not saved but done
    again from the teacher's last state (seconds, and deterministic).
    """
    progress = progress or Progress()
    method = config.method_record
    seeds = Seeds.of(config.seed)
    teacher_checkpoints = learner_checkpoints = None
    if checkpoints is not None:
        every = config.checkpoints
        teacher_checkpoints = checkpoints.stage("teacher", every.teacher_epochs)
        learner_checkpoints = checkpoints.stage("learner", every.learner_updates)
        saved_teacher = teacher_checkpoints.resume
        # (A shared teacher is whole, and the very teacher of this run: its id is the run's.)
        if method.planner is not None and (
            saved_teacher is None or len(saved_teacher["epochs"]) < config.teacher.epochs
        ):
            learner_checkpoints.resume = None  # a learner needs its teacher's whole state
        shared = checkpoints.shared if checkpoints.teacher_shared else None
        line = resume_line(
            teacher_checkpoints.resume,
            learner_checkpoints.resume,
            shared.teacher_id if shared is not None else None,
        )
        if line is not None and progress.on_notice is not None:
            progress.on_notice(line)
    teacher = None
    rows = MethodRows()
    if method.planner is not None:
        teacher = teacher_of(
            task,
            config,
            device,
            progress.on_epoch,
            progress.on_pretrain_epoch,
            teacher_checkpoints,
        )
        rows = teacher_rows(teacher, task)
        rows.trained.model = teacher.model
    if not method.learner:
        return rows

    if teacher is None:
        spent = 0
        model = build_trpo(task, config.learner, seeds.learner, config.learner.log_std_init)
    else:
        model, spent = _warm_started_trpo(task, config, teacher, seeds, rows, device)
    result = train(
        model,
        task,
        config.learner,
        seeds.evaluation,
        progress.on_evaluation,
        progress.tensorboard_dir,
        learner_checkpoints,
        spent,
    )
    learner_rows(result, spent, rows)
    rows.trained.trpo = model
    env = model.get_env()
    if env is not None:
        env.close()
    return rows
