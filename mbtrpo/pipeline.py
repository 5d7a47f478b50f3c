"""One experiment end to end: configuration in, rows in the result store out.

Only this module writes results; the stages (:mod:`mbtrpo.teacher`, later the learner) return
values. A finished configuration is recognised by its run id and not run again.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import functools
import json
import math
import platform
import socket
import subprocess
import time
import traceback
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from mbtrpo.config import ConfigError, ExperimentConfig
from mbtrpo.devices import resolve_device
from mbtrpo.methods import Progress, run_method
from mbtrpo.results import SCHEMA_VERSION, ResultStore
from mbtrpo.tasks import make_task

PACKAGES = ("mbtrpo", "torch", "gymnasium", "numpy", "pandas", "pyarrow", "pydantic")


@functools.cache
def code_version() -> str:
    """``git describe`` of the source tree when it is a checkout, else the package version."""
    source = Path(__file__).resolve().parent.parent
    try:
        described = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=source,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        described = ""
    return described or f"mbtrpo-{metadata.version('mbtrpo')}"


@functools.cache
def package_versions() -> str:
    """JSON object of the versions of Python and the packages that shape the results."""
    versions = {"python": platform.python_version()}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return json.dumps(versions, sort_keys=True)


@dataclass(frozen=True)
class RunSummary:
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


def steps_to_goal(episodes: pd.DataFrame) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Lengths of the goal-reaching episodes of an ``episodes`` frame (Table I's sample)."""
    return episodes.loc[episodes["reached_goal"].astype(bool), "length"].to_numpy(float)


def summarise(store: ResultStore, config: ExperimentConfig) -> RunSummary:
    """Headline numbers of ``config``'s run, read from that run's own files in the store."""
    run_id = config.run_id()
    key = (config.task, config.method, run_id)
    run = store.read_run("runs", *key).iloc[0]
    curves = store.read_run("curves", *key)
    pretrain_samples = int(curves.loc[curves["stage"] == "pretrain", "real_samples"].sum())
    learner = curves[curves["stage"] == "learner"].sort_values("step")
    real_samples = int(curves["real_samples"].max()) if len(curves) else 0
    curves = curves[curves["stage"] == "teacher"]
    episodes = store.read_run("episodes", *key)
    to_goal = steps_to_goal(episodes)
    return RunSummary(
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
    )


def _run_row(config: ExperimentConfig, started_at: dt.datetime) -> dict[str, Any]:
    """The ``runs`` row of ``config`` without its outcome (status, error, end, wall time)."""
    return {
        "run_id": config.run_id(),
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
        "device": _device_label(config),
    }


def _device_label(config: ExperimentConfig) -> str:
    """The device the run's model and planners use, by name (the learner is always the CPU)."""
    try:
        device = resolve_device(config)
    except ConfigError:
        return f"{config.device} (unavailable)"
    if device.type == "cuda":
        return f"cuda ({torch.cuda.get_device_name(device)})"
    return device.type


def record_failure(
    config: ExperimentConfig,
    store: ResultStore,
    error: str,
    started_at: dt.datetime | None = None,
    wall_time_s: float = math.nan,
) -> None:
    """Write a ``failed`` runs row for ``config`` (e.g. a sweep trial whose worker kept dying)."""
    now = dt.datetime.now(dt.UTC)
    row = _run_row(config, started_at or now) | {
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
) -> RunSummary:
    """Run ``config`` and write its rows to ``store``; a finished run is not run again.

    A run that raises is recorded with status ``failed`` and its error (no curves or episodes)
    and reported in the summary; interrupting it (Ctrl-C) writes nothing.
    """
    run_id = config.run_id()
    if store.is_finished(config.task, config.method, run_id):
        return dataclasses.replace(summarise(store, config), skipped=True)

    torch.set_num_threads(config.threads)
    run_row = _run_row(config, dt.datetime.now(dt.UTC))
    started = time.perf_counter()
    try:
        rows = run_method(make_task(config.task), config, progress)
    except Exception as error:
        last = traceback.extract_tb(error.__traceback__)[-1]
        where = f" at {Path(last.filename).name}:{last.lineno}"
        message = f"{type(error).__name__}: {error}{where}"
        record_failure(config, store, message, run_row["started_at"], time.perf_counter() - started)
        return summarise(store, config)

    run_row |= {
        "status": "ok",
        "finished_at": dt.datetime.now(dt.UTC),
        "wall_time_s": time.perf_counter() - started,
    }
    store.write_run(run_row, rows.curves, rows.episodes)
    return summarise(store, config)
