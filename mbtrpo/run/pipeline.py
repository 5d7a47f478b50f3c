"""One experiment end to end: configuration in, rows in the result store out.

The run is resolved once (:mod:`mbtrpo.run.resolved`), its method's stages run
(:mod:`mbtrpo.run.methods`), and its rows and artefacts written here: of one experiment, only
this module writes results (the stages, :mod:`mbtrpo.core.teacher`, :mod:`mbtrpo.core.transfer`
and :mod:`mbtrpo.core.learner`, return values; a search's own table, ``trials.parquet``, is
written by :mod:`mbtrpo.sweep.tune_outcome`). A finished configuration is recognised by its run
id and not run again.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
import socket
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.sections import ConfigError
from mbtrpo.core.checkpoint import ResumeError
from mbtrpo.core.devices import device_label
from mbtrpo.errors import error_line
from mbtrpo.provenance import code_version, package_versions, run_source_fingerprint
from mbtrpo.results.lock import claim_run
from mbtrpo.results.records import Stage
from mbtrpo.results.schema import SCHEMA_VERSION
from mbtrpo.results.store import ResultStore
from mbtrpo.run.artifacts import write_artifacts
from mbtrpo.run.checkpoints import RunCheckpoints, config_digest
from mbtrpo.run.method_rows import MethodRows
from mbtrpo.run.methods import run_method
from mbtrpo.run.progress import Progress
from mbtrpo.run.resolved import ResolvedRun, device_of, resolve_run
from mbtrpo.run.teachers import SharedTeacher, shared_teacher_id


@dataclass(frozen=True)
class RunResult:
    """The headline numbers of one run, read back from the result store."""

    run_id: str
    status: str
    skipped: bool
    """True when the run was already finished and nothing was run."""
    goals: int
    steps_to_goal_mean: float
    steps_to_goal_std: float
    collisions: int
    planner_steps: int
    """Real steps the planner executed (random pretraining samples not counted)."""
    wall_time_s: float
    real_samples: int
    """Every real environment step the method cost (random data, planner, TRPO)."""
    learner_samples: int | None = None
    """TRPO's own step counter (None for teacher-only methods)."""
    eval_first: float | None = None
    """Mean deterministic evaluation return before the first TRPO update."""
    eval_last: float | None = None
    """Mean deterministic evaluation return at the end of training."""
    error: str | None = None
    planning_precision: str | None = None
    """The precision the planners ran in (``auto`` resolved); None without a planner."""


def steps_to_goal(episodes: pd.DataFrame) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Lengths of the teacher's goal-reaching episodes in an ``episodes`` frame (Table I's
    sample; the clone's, DAgger's and the evaluations' episodes say whether they reached the
    goal too, but they are not the teacher's)."""
    teacher = episodes[episodes["stage"].astype(str) == Stage.TEACHER]
    return teacher.loc[teacher["reached_goal"].fillna(False).astype(bool), "length"].to_numpy(float)


def run_result(store: ResultStore, config: ExperimentConfig, run_id: str) -> RunResult:
    """Headline numbers of ``config``'s run ``run_id``, read from its own files in the store."""
    key = (config.task, config.method, run_id)
    run = store.read_run("runs", *key).iloc[0]
    curves = store.read_run("curves", *key)
    pretrain_samples = int(curves.loc[curves["stage"] == Stage.PRETRAIN, "real_samples"].sum())
    learner = curves[curves["stage"] == Stage.LEARNER].sort_values("step")
    real_samples = int(curves["real_samples"].max()) if len(curves) else 0
    curves = curves[curves["stage"] == Stage.TEACHER]
    episodes = store.read_run("episodes", *key)
    to_goal = steps_to_goal(episodes)
    return RunResult(
        run_id=run_id,
        status=str(run["status"]),
        skipped=False,
        goals=len(to_goal),
        steps_to_goal_mean=float(to_goal.mean()) if len(to_goal) else math.nan,
        steps_to_goal_std=float(to_goal.std(ddof=1)) if len(to_goal) > 1 else math.nan,
        collisions=int(curves["collisions"].sum()) if len(curves) else 0,
        planner_steps=int(curves["real_samples"].max()) - pretrain_samples if len(curves) else 0,
        wall_time_s=float(run["wall_time_s"]),
        real_samples=real_samples,
        learner_samples=int(learner["learner_samples"].iloc[-1]) if len(learner) else None,
        eval_first=float(learner["eval_return_mean"].iloc[0]) if len(learner) else None,
        eval_last=float(learner["eval_return_mean"].iloc[-1]) if len(learner) else None,
        error=None if pd.isna(run["error"]) else str(run["error"]),
        planning_precision=None
        if pd.isna(run["planning_precision"])
        else str(run["planning_precision"]),
    )


def _run_row(
    config: ExperimentConfig, run_id: str, device: str, started_at: dt.datetime
) -> dict[str, Any]:
    """The ``runs`` row of ``config`` without its outcome (status, error, end, wall time)."""
    return {
        "run_id": run_id,
        "schema_version": SCHEMA_VERSION,
        "experiment": config.experiment,
        "task": config.task,
        "method": config.method,
        "seed": config.seed,
        "config": config.canonical_json(),
        "code_version": code_version(),
        "package_versions": package_versions(),
        "started_at": started_at,
        "host": socket.gethostname(),
        "device": device,
        "node_id": _ray_node_id(),
    }


def _ray_node_id() -> str | None:
    """The Ray node this process runs on (a Ray sweep trial's worker), or None outside Ray."""
    import sys

    if "ray" not in sys.modules:  # never import Ray just to find out
        return None
    import ray

    if not ray.is_initialized():
        return None
    return str(ray.get_runtime_context().get_node_id())


def _device(config: ExperimentConfig) -> tuple[torch.device | ConfigError, str]:
    """The device of the run's model and planners and its label (the learner is the CPU);
    the problem instead when the configured device is absent here (the run then fails)."""
    try:
        device = device_of(config)
    except ConfigError as problem:
        return problem, f"{config.device} (unavailable)"
    return device, device_label(device)


def record_failure(
    config: ExperimentConfig,
    store: ResultStore,
    error: str,
    started_at: dt.datetime | None = None,
    wall_time_s: float = math.nan,
) -> None:
    """Write a ``failed`` runs row for ``config`` (e.g. a sweep trial whose worker kept dying)."""
    now = dt.datetime.now(dt.UTC)
    _, device = _device(config)
    row = _run_row(config, config.run_id(), device, started_at or now) | {
        "status": "failed",
        "error": error,
        "finished_at": now,
        "wall_time_s": wall_time_s,
    }
    store.write_run(row)


def run_experiment(
    config: ExperimentConfig,
    store: ResultStore,
    progress: Progress | None = None,
    force: bool = False,
) -> RunResult:
    """Run ``config`` and write its rows to ``store``; a finished run is not run again unless
    ``force`` (its files and artefacts are then replaced, each atomically, never duplicated).

    A run that raises is recorded with status ``failed`` and its error (no curves or episodes)
    and reported in the summary; interrupting it (Ctrl-C) writes nothing. The run holds the
    store's shared lock and claims its run id first (:mod:`mbtrpo.results.lock`): a run that
    another live process has claimed is not run here (status ``claimed``, :func:`claimed_result`).
    """
    run_id = config.run_id()
    if not force and store.is_finished(config.task, config.method, run_id):
        return dataclasses.replace(run_result(store, config, run_id), skipped=True)
    with store.writing():  # the format marker first, then the store's shared lock
        claim = claim_run(store.root, run_id)
        if isinstance(claim, str):  # another live process runs it: never computed twice
            return claimed_result(run_id, claim)
        try:
            if not force and store.is_finished(config.task, config.method, run_id):
                return dataclasses.replace(run_result(store, config, run_id), skipped=True)
            return _run_claimed(config, store, run_id, progress, force)
        finally:
            claim.release()


def claimed_result(run_id: str, holder: str) -> RunResult:
    """What a run claimed by another live process (``holder``, in words) gives: not run here,
    no numbers; status ``claimed``, its ``error`` who runs it."""
    nan = math.nan
    return RunResult(run_id, CLAIMED, True, 0, nan, nan, 0, 0, nan, 0, error=f"run by {holder}")


CLAIMED = "claimed"
"""The status of a :class:`RunResult` of a run that another live process runs."""


def _run_claimed(
    config: ExperimentConfig,
    store: ResultStore,
    run_id: str,
    progress: Progress | None,
    force: bool,
) -> RunResult:
    """:func:`run_experiment` of a run this process has claimed."""
    # The format marker first: a run killed before its first table file leaves a store that
    # opens (its artefacts alone would make the directory a foreign one).
    store.initialise()
    if force:  # the run is unfinished from here on: a kill leaves nothing counted as finished
        store.unfinish(config.task, config.method, run_id)
    checkpoints = _checkpoints(config, store, run_id, progress)
    if force and checkpoints is not None:
        checkpoints.delete()
    torch.set_num_threads(config.threads)
    device, label = _device(config)
    run_row = _run_row(config, run_id, label, dt.datetime.now(dt.UTC))
    started, cpu_started = time.perf_counter(), time.process_time()

    def spent() -> tuple[float, float]:
        """The run's (wall, CPU) seconds so far; a continued run's earlier ones included."""
        before = checkpoints.spent if checkpoints is not None else (0.0, 0.0)
        return (
            before[0] + time.perf_counter() - started,
            before[1] + time.process_time() - cpu_started,
        )

    if checkpoints is not None:
        checkpoints.clock = spent
    try:
        if isinstance(device, ConfigError):
            raise device
        # The run resolved once, with the run's threads: `auto` measured here (or taken from
        # the checkpoint the run continues from); its row says which precision ran.
        saved = checkpoints.saved_precision() if checkpoints is not None else None
        run = resolve_run(config, device, saved)
        if run.precision is not None:
            run_row["planning_precision"] = run.precision
            if checkpoints is not None:
                checkpoints.planning_precision = run.precision
        rows = _run_method(run, progress, checkpoints)
        # Artefacts before the runs row: a run is finished only once everything is written.
        if config.artifacts:
            written = write_artifacts(store.root, config, run_id, rows.trained)
            run_row["artifacts"] = written.folder
            run_row["artifacts_sha256"] = written.manifest
    except Exception as error:
        store.write_run(run_row | {"error": _failure(error)} | _ended("failed", *spent()))
        return run_result(store, config, run_id)

    run_row |= _ended("ok", *spent())
    store.write_run(
        run_row, [row.as_row() for row in rows.curves], [row.as_row() for row in rows.episodes]
    )
    if checkpoints is not None:  # finished: its rows and artefacts are what is kept
        checkpoints.delete()
    return run_result(store, config, run_id)


def _failure(error: Exception) -> str:
    """A failed run's error as its runs row keeps it: the exception and where it was raised."""
    last = traceback.extract_tb(error.__traceback__)[-1]
    return f"{type(error).__name__}: {error} at {Path(last.filename).name}:{last.lineno}"


def _ended(status: str, wall: float, cpu: float) -> dict[str, object]:
    """A runs row's outcome: ``status``, the end and the (wall, CPU) seconds spent."""
    return {
        "status": status,
        "finished_at": dt.datetime.now(dt.UTC),
        "wall_time_s": wall,
        "cpu_time_s": cpu,
    }


def _checkpoints(
    config: ExperimentConfig, store: ResultStore, run_id: str, progress: Progress | None
) -> RunCheckpoints | None:
    """The run's checkpoints in ``store`` (None when ``checkpoints.enabled`` is off), with the
    shared teacher of its teacher id (:mod:`mbtrpo.run.teachers`)."""
    if not config.checkpoints.enabled:
        return None
    notice = progress.on_notice if progress is not None else None
    # A user's task computes with its own code too (its factory's module and package).
    source = run_source_fingerprint(config.task)
    checkpoints = RunCheckpoints(
        store.root,
        config.task,
        config.method,
        run_id,
        code_version(),
        source,
        notice,
        config_digest(config),
    )
    checkpoints.on_saved = progress.on_checkpoint if progress is not None else None
    shared_id = shared_teacher_id(config)  # of the configuration as given: `auto` unresolved
    if shared_id is not None:
        checkpoints.shared = SharedTeacher(
            store.root,
            config.task,
            shared_id,
            config.teacher.epochs,
            checkpoints.code_version,
            source,
            notice,
        )
    return checkpoints


def _run_method(
    run: ResolvedRun, progress: Progress | None, checkpoints: RunCheckpoints | None
) -> MethodRows:
    """:func:`run_method`, continued from ``checkpoints`` (or a shared teacher); once more from
    the beginning when they cannot be continued exactly (an environment that replays
    differently, a state that cannot be restored), in one line naming the files set aside."""
    try:
        return run_method(run, progress, checkpoints)
    except ResumeError as error:
        if checkpoints is None or not (checkpoints.exists() or checkpoints.teacher_shared):
            raise
        files = [f"checkpoint {file}" for file in checkpoints.continued_from()]
        if checkpoints.teacher_shared and checkpoints.shared is not None:
            files.insert(0, f"shared teacher {checkpoints.shared.file}")
        if progress is not None and progress.on_notice is not None:
            why = error_line(error)
            progress.on_notice(
                f"{' and '.join(files) or 'its checkpoint'} cannot be continued ({why}); not "
                "used (deleted): the run starts again from its beginning"
            )
        checkpoints.start_over()
        return run_method(run, progress, checkpoints)
