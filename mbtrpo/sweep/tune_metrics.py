"""A search trial's objective read back from the result store: one value per run, and the mean
over the trial's seeds (``seeds:`` of a tune file, :mod:`mbtrpo.sweep.tune_file`).

A trial that reports once (a clone metric, or several seeds) runs its seeds one after another
and then reads each run's value from that run's own ``curves`` rows (:func:`run_objective`), so
that a run already in the store (a retried trial, a configuration sampled twice) counts as much
as one run now:

    teacher_goals             stage teacher: the sum of ``goals`` over the epochs
    teacher_reward            stage teacher: the mean of ``reward`` over the epochs
    eval_return               stage learner: the last evaluation's ``eval_return_mean``
    eval_return_mean          stage learner: the mean of ``eval_return_mean`` over evaluations
    clone_retention           stage clone: ``retention`` (NaN where the teacher's return <= 0)
    clone_return              stage clone: ``eval_return_mean`` (the clone, deterministic)
    clone_explained_variance  stage clone: ``explained_variance`` (held-out pairs)
    jumpstart                 stage learner, step 0: ``eval_return_mean``

These are the values the per-epoch and per-evaluation reports of a single-seed trial end on.
The trial's objective is the mean of its seeds' **finite** values (:func:`seed_mean`), with
their count: a seed whose value is NaN (retention of a teacher whose return is not positive)
is left out, not averaged as a zero. Since every trial of a search runs the same seeds on the
same shared teachers, a NaN that comes from the teacher leaves out the same seed in every
trial, and the means stay comparable. A trial with no finite value has objective NaN, which
Optuna records as a failed trial (it learns nothing from it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.results.records import Stage
from mbtrpo.results.store import ResultStore

CLONE_COLUMNS = {
    "clone_retention": "retention",
    "clone_return": "eval_return_mean",
    "clone_explained_variance": "explained_variance",
}
"""The ``curves`` column of each clone metric (stage ``clone``)."""


class MissingRows(RuntimeError):
    """A finished run lacks the rows its metric is read from (a run stored by older code)."""


def run_objective(store: ResultStore, config: ExperimentConfig, metric: str) -> float:
    """The value of ``metric`` (an objective of a tune file) for the finished run of ``config``
    in ``store``, from its ``curves`` rows; NaN where the store holds NaN."""
    run_id = config.run_id()
    curves = store.read_run("curves", config.task, config.method, run_id)

    def rows(stage: Stage) -> pd.DataFrame:
        found = curves[curves["stage"] == stage].sort_values("step", kind="stable")
        if found.empty:
            raise MissingRows(
                f"run {run_id} (seed {config.seed}) has no curves rows of stage {stage}"
            )
        return found

    if metric in CLONE_COLUMNS:
        return _number(rows(Stage.CLONE)[CLONE_COLUMNS[metric]].iloc[-1])
    if metric == "jumpstart":
        first = rows(Stage.LEARNER)
        first = first[first["step"] == 0]
        if first.empty:
            raise MissingRows(f"run {run_id} (seed {config.seed}) has no evaluation at step 0")
        return _number(first["eval_return_mean"].iloc[0])
    if metric == "teacher_goals":
        return _number(rows(Stage.TEACHER)["goals"].sum())
    if metric == "teacher_reward":
        return _number(rows(Stage.TEACHER)["reward"].mean())
    if metric == "eval_return":
        return _number(rows(Stage.LEARNER)["eval_return_mean"].iloc[-1])
    if metric == "eval_return_mean":
        return _number(rows(Stage.LEARNER)["eval_return_mean"].mean())
    raise ValueError(f"unknown objective metric {metric!r}")


def _number(value: object) -> float:
    """A stored value as a float: a null is NaN."""
    return math.nan if pd.isna(value) else float(value)  # type: ignore[arg-type]


@dataclass(frozen=True)
class SeedMean:
    """A trial's objective over its seeds."""

    value: float
    """The mean of the finite values; NaN when none is finite."""
    finite: int
    """How many seeds the mean is over."""
    per_seed: dict[int, float]
    """Each seed's value (NaN included), in the trial's order."""

    @property
    def left_out(self) -> list[int]:
        """The seeds whose value was NaN (not in the mean)."""
        return [seed for seed, value in self.per_seed.items() if not math.isfinite(value)]


def seed_mean(per_seed: dict[int, float]) -> SeedMean:
    """The mean of the finite values of ``per_seed`` (seed -> value), and their count."""
    finite = [value for value in per_seed.values() if math.isfinite(value)]
    value = sum(finite) / len(finite) if finite else math.nan
    return SeedMean(value, len(finite), dict(per_seed))


def seed_column(seed: int) -> str:
    """The key of one seed's value in a trial's last report and in ``trials.parquet``."""
    return f"objective_seed{seed}"


SEEDS_FINITE = "seeds_finite"
"""The key of the count of seeds a trial's objective is the mean over."""
