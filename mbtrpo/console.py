"""The commands that do their work in this process and report it on the console.

``mbtrpo run``: one experiment, with a progress bar and a closing line; ``mbtrpo evaluate`` and
``mbtrpo render``: a saved run played (:mod:`mbtrpo.run.replay`), its return or its episode's file.

The bar advances once per teacher epoch and once per learner evaluation, showing the latest
metrics the task defines (goals and collisions only where the task has them); ``--tensorboard``
logs the same events. It is a bar on a terminal, else one line per step (a log file gets no
carriage returns: :mod:`mbtrpo.console_bars`). The closing line says what the run did, or that
it was already finished.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from mbtrpo.config.building import build_config, parse_assignment, read_config_file
from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.reads import given_keys, unread_warning
from mbtrpo.config.sections import SEED_LIMIT, ConfigError
from mbtrpo.errors import EXIT_OK, EXIT_RUN_FAILED, counted, fail, long_name, printable

# The results modules (pyarrow, pandas) and the stages (torch) load inside the command, so that
# bad-input errors come back at once.
if TYPE_CHECKING:
    from mbtrpo.core.learner import Evaluation
    from mbtrpo.core.teacher_state import EpochMetrics
    from mbtrpo.results.store import ResultStore
    from mbtrpo.run import LoadedRun, RunResult
    from mbtrpo.run.trackers import RunTracker
    from mbtrpo.tasks import Task


def run_command(args: argparse.Namespace) -> int:
    """``mbtrpo run``: build the configuration, check ``--out``, run (or skip) the experiment."""
    config, store = _checked_inputs(args)  # before torch and sb3 load: refusals come at once

    from mbtrpo.results.store import ResultsError, StoreWriteError
    from mbtrpo.run import Progress, run_experiment
    from mbtrpo.tasks import make_task

    for warning in config.warnings():
        print(f"warning: {warning}", file=sys.stderr)
    # No bar for a run that is already finished: it would only flash before the closing line.
    finished = store.is_finished(config.task, config.method, config.run_id()) and not args.force
    if finished:
        _note_other_code(store, config)
    if args.capture_video:
        from mbtrpo.run.video import choose_headless_gl

        choose_headless_gl()  # before MuJoCo loads with the task: it reads MUJOCO_GL once
    task = make_task(config.task, config.task_options)
    board = None
    trackers: list[RunTracker] = []
    if not finished:
        if args.trackers:  # first: one that cannot be opened ends the run before any write
            from mbtrpo.run.trackers import open_trackers

            local_out = None if store.root.remote else store.root.path
            try:
                trackers = open_trackers(args.trackers, config, local_out)
            except ValueError as error:
                fail(str(error))
        if args.tensorboard:
            from mbtrpo.run.trackers import TensorBoardRun

            board = TensorBoardRun(config, Path(args.tensorboard))
            trackers.insert(0, board)
    bar = _ProgressBar(config, task, list(trackers), disable=args.quiet or finished)
    ok = False
    try:
        progress = Progress(
            bar.on_epoch,
            bar.on_evaluation,
            str(board.directory) if board is not None else None,
            bar.on_pretrain_epoch,
            bar.on_notice,
            bar.on_checkpoint,
        )
        summary = run_experiment(config, store, progress, force=args.force)
        ok = summary.status == "ok"
        if ok and not summary.skipped:  # the trackers get the artefacts, the episode
            from mbtrpo.run.outputs import hand_over

            hand_over(store, config, summary.run_id, trackers, args.capture_video, bar.on_notice)
    except StoreWriteError as error:  # a full disk, a read-only store: nothing half-written
        print(f"mbtrpo: error: {printable(str(error))}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except ResultsError as error:  # `check --repair` holds the store: refused before the run
        fail(str(error))
    finally:
        bar.close()
        for tracker in trackers:
            tracker.close(ok)
    label = _label(config)
    if summary.status == "claimed":  # another live process runs it: not computed twice
        fail(f"{label}: run {summary.run_id} is {summary.error}; not run twice")
    if summary.status != "ok":
        why = printable(str(summary.error))
        print(f"{label}: failed: {why}; recorded in {printable(args.out)}", file=sys.stderr)
        return EXIT_RUN_FAILED
    print(closing_line(config, task, summary, args.out))
    return EXIT_OK


def _checked_inputs(args: argparse.Namespace) -> tuple[ExperimentConfig, ResultStore]:
    """The configuration and the store of ``mbtrpo run``, every input checked before any write
    (bad input ends the command with one line and exit code 2)."""
    from mbtrpo.sweep.files import import_tasks_or_fail

    import_tasks_or_fail(args.imports)
    overrides: dict[str, Any] = {}
    for key, value in (("task", args.task), ("method", args.method), ("seed", args.seed)):
        if value is not None:
            overrides[key] = value
    if args.epochs is not None:
        overrides["teacher.epochs"] = args.epochs
    if args.no_aggregation:
        overrides["teacher.aggregation"] = False
    try:  # the configuration first: refusing it needs neither pandas nor torch (well under 1 s)
        file_values = read_config_file(args.config) if args.config else {}
        assignments = [parse_assignment(text) for text in args.assignments]
        config = build_config(file_values, overrides, assignments)
    except ConfigError as error:
        fail(str(error))
    if args.capture_video:
        from mbtrpo.run.outputs import capture_video_problem

        problem = capture_video_problem(config, bool(args.tensorboard or args.trackers))
        if problem is not None:
            fail(problem)
    from mbtrpo.results.check import open_for_writing
    from mbtrpo.results.storage import ResultsError, is_remote
    from mbtrpo.results.store import probe_writable

    if args.tensorboard or args.trackers:
        from mbtrpo.sweep.tracking import check_available, tracking_problem

        wanted = [*(["tensorboard"] if args.tensorboard else []), *args.trackers]
        problem = check_available(wanted) or tracking_problem(
            args.trackers, None, args.out, is_remote(args.out)
        )
        if problem is not None:
            fail(problem.replace("tracking: ", "--track ", 1))
    try:
        if args.tensorboard:
            probe_writable(Path(args.tensorboard), "--tensorboard")
        from mbtrpo.run.resolved import device_of  # torch: only once the configuration is valid

        device_of(config)  # a device this machine lacks is bad input, before any write
        from mbtrpo.tasks import behaviour_filter_problem, task_problem

        task_refused = task_problem(config.task, config.task_options)  # a plugin's mistake
        behaviour_filter = config.transfer.behaviour_filter
        if task_refused is None and behaviour_filter and config.method_record.transfers:
            task_refused = behaviour_filter_problem(
                config.task, config.task_options, behaviour_filter
            )
        if task_refused is not None:
            fail(task_refused)
        store = open_for_writing(args.out)
    except (ConfigError, ResultsError) as error:
        fail(str(error))
    # Every input is usable: now the settings given that the method never reads, once each.
    unread = unread_warning([config.method_record], given_keys(file_values, overrides, assignments))
    if unread is not None:
        print(f"warning: {unread}", file=sys.stderr)
    return config, store


def _note_other_code(store: ResultStore, config: ExperimentConfig) -> None:
    """A finished run made by other code: say so (``--force`` runs it again)."""
    from mbtrpo.provenance import code_version

    run = store.read_run("runs", config.task, config.method, config.run_id()).iloc[0]
    if str(run["code_version"]) != code_version():
        print(
            f"note: run {config.run_id()} was made by code {run['code_version']}, this is "
            f"{code_version()}; --force runs it again",
            file=sys.stderr,
        )


def _label(config: ExperimentConfig) -> str:
    return printable(f"{config.method} on {config.task} (seed {config.seed})")


class _Listener(Protocol):
    """What the bar forwards each event to: TensorBoard's board, MLflow's and W&B's runs."""

    def on_epoch(self, metrics: EpochMetrics) -> None: ...

    def on_evaluation(self, evaluation: Evaluation) -> None: ...


class _ProgressBar:
    """A progress bar (:func:`~mbtrpo.console_bars.progress_bar`) of one step per teacher epoch
    and per learner evaluation, forwarding each event to the ``listeners`` (TensorBoard, MLflow,
    W&B)."""

    def __init__(
        self, config: ExperimentConfig, task: Task, listeners: list[_Listener], disable: bool
    ) -> None:
        from mbtrpo.console_bars import progress_bar

        self.task = task
        self.listeners = listeners
        self.pretrain_epochs = config.dynamics.pretrain_epochs
        self.label = _label(config)
        self.bar = progress_bar(progress_total(config), self.label, "stage", disable)

    def on_epoch(self, metrics: EpochMetrics) -> None:
        shown: dict[str, Any] = {"epoch": metrics.epoch, "reward": f"{metrics.reward:.0f}"}
        if self.task.goal is not None:  # only the metrics the task defines
            shown["goals"] = metrics.goals
        if self.task.collision is not None:
            shown["collisions"] = metrics.collisions
        self.bar.set_postfix(shown)
        self.bar.update()
        for listener in self.listeners:
            listener.on_epoch(metrics)

    def on_evaluation(self, evaluation: Evaluation) -> None:
        self.bar.set_postfix(
            learner_samples=evaluation.learner_samples,
            eval_return=f"{evaluation.return_mean:.1f}",
        )
        self.bar.update()
        for listener in self.listeners:
            listener.on_evaluation(evaluation)

    def on_pretrain_epoch(self, epoch: int, loss: float) -> None:
        self.bar.set_postfix(
            model_pretraining=f"{epoch}/{self.pretrain_epochs}", loss=f"{loss:.3f}"
        )

    def on_checkpoint(self, text: str) -> None:
        """A line when a checkpoint is written, above the bar (none with ``--quiet``)."""
        if not self.bar.disable:
            self.on_notice(text)

    def on_notice(self, text: str) -> None:
        """A line about the run itself (it continues from a checkpoint), above the bar."""
        from tqdm import tqdm

        tqdm.write(f"{self.label}: {text}", file=sys.stderr)

    def close(self) -> None:
        self.bar.close()


def progress_total(config: ExperimentConfig) -> int:
    """Progress-bar steps: one per teacher epoch and one per learner evaluation."""
    method = config.method_record
    total = config.teacher.epochs if method.planner is not None else 0
    if method.learner:
        total += config.learner.max_evaluations()
    return total


def closing_line(config: ExperimentConfig, task: Task, summary: RunResult, out: str) -> str:
    """What a finished run did: the teacher's metrics the task defines, the learner's first and
    last evaluation, real samples, wall time, where the results are."""
    prefix = "already finished, nothing run: " if summary.skipped else ""
    parts = []
    if summary.planner_steps > 0:
        teacher = []  # only the metrics the task defines (HalfCheetah has no goal, no collisions)
        if task.goal is not None:
            teacher.append(
                _format_goals(summary.goals, summary.steps_to_goal_mean, summary.steps_to_goal_std)
            )
        if task.collision is not None:
            teacher.append(counted(summary.collisions, "collision step"))
        teacher.append(counted(summary.planner_steps, "planner step"))
        if config.dynamics.planning_precision == "auto" and summary.planning_precision:
            teacher.append(f"planned in {summary.planning_precision} (auto)")
        parts.append("teacher " + ", ".join(teacher))
    if summary.eval_first is not None and summary.eval_last is not None:
        parts.append(
            f"learner eval return {summary.eval_first:.1f} -> {summary.eval_last:.1f} "
            f"after {counted(summary.learner_samples or 0, 'TRPO step')}"
        )
    if not parts:  # no planner step and no evaluation (`--epochs 0` of a teacher)
        parts.append("no planner steps")
    return (
        f"{prefix}{_label(config)}: {'; '.join(parts)}; "
        f"{counted(summary.real_samples, 'real sample')}, "
        f"{summary.wall_time_s:.0f} s; results in {out} (run {summary.run_id})"
    )


def _format_goals(goals: int, mean: float, std: float) -> str:
    if goals == 0:
        return "reached the goal 0 times"
    spread = "" if math.isnan(std) else f" ± {std:.1f}"
    return f"reached the goal {counted(goals, 'time')} ({mean:.1f}{spread} steps)"


def _load_for_replay(args: argparse.Namespace) -> LoadedRun:
    from mbtrpo.results.storage import ResultsError
    from mbtrpo.run import load_run
    from mbtrpo.sweep.files import import_tasks_or_fail

    import_tasks_or_fail(args.imports)
    if args.seed is not None and not 0 <= args.seed < SEED_LIMIT:  # a run's seed's bounds
        fail(f"--seed {args.seed}: must be >= 0 and < {SEED_LIMIT}")
    try:
        run = load_run(args.results, args.run_id, trust_pickles=args.trust_pickles)
    except (ResultsError, ConfigError) as error:
        fail(str(error))
    if args.teacher and run.planner is None:
        fail(f"run {args.run_id} ({run.config.method}) has no teacher")
    return run


def _replay_seed(args: argparse.Namespace, run: LoadedRun) -> int:
    """``--seed``, or the run's evaluation seed: the reset of its learner's recorded
    evaluations' first episode (10,000 + the run's seed)."""
    from mbtrpo.run.seeds import Seeds

    return int(args.seed) if args.seed is not None else Seeds.of(run.config.seed).evaluation


def evaluate_command(args: argparse.Namespace) -> int:
    """``mbtrpo evaluate``: a saved run's policy (or teacher) over whole episodes."""
    import numpy as np

    from mbtrpo.run import evaluate_run

    if args.episodes is not None and not 1 <= args.episodes <= 1000:
        fail(f"--episodes {args.episodes}: must be in 1..1000")
    run = _load_for_replay(args)
    seed = _replay_seed(args, run)
    episodes = args.episodes
    if episodes is None:  # the learner's own evaluation: its last curve point comes back
        episodes = 5 if args.teacher or run.policy is None else run.config.learner.eval_episodes
    from mbtrpo.console_bars import progress_bar

    bar = progress_bar(episodes, f"evaluating {args.run_id}", "episode")

    def shown(episode: int, value: float) -> None:
        bar.set_postfix(episode_return=f"{value:.1f}")
        bar.update()

    try:
        returns = evaluate_run(run, episodes, seed, args.teacher, args.stochastic, on_episode=shown)
    except ValueError as error:  # e.g. a teacher-only run whose model was not kept
        fail(str(error))
    finally:
        bar.close()
    who = "teacher" if args.teacher or run.policy is None else "policy"
    mode = "stochastic" if args.stochastic else "deterministic"
    spread = f" ± {np.std(returns, ddof=1):.1f}" if len(returns) > 1 else ""
    print(
        f"run {args.run_id} ({run.config.method} on {run.config.task}, {who}, {mode}): "
        f"return {np.mean(returns):.1f}{spread} over {counted(len(returns), 'episode')} "
        f"from reset seed {seed}"
    )
    return EXIT_OK


def render_command(args: argparse.Namespace) -> int:
    """``mbtrpo render``: one episode of a saved run into a GIF, MP4 or PNG."""
    from mbtrpo.results.store import ResultsError, probe_writable
    from mbtrpo.run import render_run
    from mbtrpo.run.video import check_format, choose_headless_gl

    out = Path(args.out)
    try:
        check_format(out)
    except ValueError as error:
        fail(str(error))
    too_long = long_name(out)
    if too_long is not None:
        fail(f"--out {printable(str(out))}: {too_long}")
    if out.is_dir():
        fail(f"--out {printable(str(out))}: is a directory")
    try:
        probe_writable(out.parent, "--out")  # before the episode, not after it
    except ResultsError as error:
        fail(str(error))
    choose_headless_gl()  # before MuJoCo loads with the run's task: it reads MUJOCO_GL once
    run = _load_for_replay(args)
    try:
        frames = render_run(run, out, _replay_seed(args, run), args.teacher, args.stochastic)
    except (ValueError, OSError) as error:
        fail(str(error))
    print(f"{out}: one episode of run {args.run_id}, {frames} frames")
    return EXIT_OK
