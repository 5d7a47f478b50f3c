"""Per-run series out of the tables, aligned across seeds, and their mean bands.

Three kinds of series feed the figures:

- a teacher metric per epoch (``curves``, stage ``teacher``): one value per epoch of 512 real
  steps (reward summed over the epoch's steps, collision steps, ...);
- TRPO's reward per epoch, from its training episodes (``episodes``, stage ``learner``): the
  rewards of single steps are not stored, so each episode's return is spread evenly over the
  steps it lasted and summed per 512 real samples (the epoch TRPO's counter was in);
- a learner's evaluation returns against real samples (``curves``, stage ``learner``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from mbtrpo.report.load import ReportData, Selection
from mbtrpo.report.stats import Array, mean_band
from mbtrpo.report.transfer_metrics import LearningCurve
from mbtrpo.results.records import Stage


@dataclass(frozen=True)
class Band:
    """The mean over seeds of one method's series, with its 95% bootstrap interval."""

    label: str
    x: Array
    mean: Array
    low: Array
    high: Array
    runs: int


def teacher_metric(data: ReportData, selection: Selection, column: str) -> pd.DataFrame:
    """``column`` of the teacher's epochs: rows are epochs (1-based), columns run ids."""
    rows = data.curves[
        data.curves["run_id"].isin(selection.run_ids) & (data.curves["stage"] == Stage.TEACHER)
    ]
    if rows.empty:
        return pd.DataFrame()
    table = rows.pivot_table(index="step", columns="run_id", values=column, aggfunc="first")
    return table.reindex(columns=[r for r in selection.run_ids if r in table.columns])


def reward_per_epoch_from_episodes(episodes: pd.DataFrame, steps_per_epoch: int = 512) -> pd.Series:
    """Summed reward per block of ``steps_per_epoch`` real samples, from finished episodes.

    ``episodes`` are one run's rows with ``real_samples`` (samples when the episode ended),
    ``length`` and ``episode_return``. Each return is spread evenly over its episode's steps;
    only blocks that finished episodes cover whole are returned (index: epoch, 1-based).
    """
    rows = episodes.dropna(subset=["real_samples", "length", "episode_return"])
    if rows.empty:
        return pd.Series(dtype=float)
    ends = rows["real_samples"].to_numpy(int)
    lengths = rows["length"].to_numpy(int)
    returns = rows["episode_return"].to_numpy(float)
    covered = int(ends.max())
    per_step = np.zeros(covered)
    for end, length, total in zip(ends, lengths, returns, strict=True):
        if length > 0:
            per_step[max(end - length, 0) : end] = total / length
    blocks = covered // steps_per_epoch
    sums = per_step[: blocks * steps_per_epoch].reshape(blocks, steps_per_epoch).sum(axis=1)
    return pd.Series(sums, index=pd.RangeIndex(1, blocks + 1, name="step"))


def learner_reward_per_epoch(
    data: ReportData, selection: Selection, steps_per_epoch: int = 512
) -> pd.DataFrame:
    """:func:`reward_per_epoch_from_episodes` of each run: rows epochs, columns run ids."""
    columns = {}
    empty = data.episodes.iloc[:0]
    for run_id in selection.run_ids:
        rows = data.learner_episode_rows.get(run_id, empty)
        series = reward_per_epoch_from_episodes(rows, steps_per_epoch)
        if not series.empty:
            columns[run_id] = series
    return pd.DataFrame(columns)


def learner_curves(data: ReportData, selection: Selection) -> dict[str, LearningCurve]:
    """The evaluation curve of each selected run that has one under ``data.protocol``."""
    curves = data.learning_curves
    return {run_id: curves[run_id] for run_id in selection.run_ids if run_id in curves}


def align(curves: dict[str, tuple[Array, Array]]) -> pd.DataFrame:
    """Curves (x, y) of several runs on one x grid: rows x, columns run ids.

    When every run has the same x values they are kept; otherwise each curve is interpolated
    linearly on the union of the x values inside the range all curves cover.
    """
    if not curves:
        return pd.DataFrame()
    xs = [x for x, _ in curves.values()]
    if all(len(x) == len(xs[0]) and np.array_equal(x, xs[0]) for x in xs):
        return pd.DataFrame({k: y for k, (_, y) in curves.items()}, index=xs[0])
    start = max(float(x.min()) for x in xs)
    stop = min(float(x.max()) for x in xs)
    grid = np.unique(np.concatenate(xs))
    grid = grid[(grid >= start) & (grid <= stop)]
    return pd.DataFrame({k: np.interp(grid, x, y) for k, (x, y) in curves.items()}, index=grid)


def band(label: str, table: pd.DataFrame) -> Band | None:
    """The mean band of ``table`` (rows x, columns runs) over the rows every run has."""
    complete = table.dropna(how="any")
    if complete.empty or complete.shape[1] == 0:
        return None
    arrays = mean_band(complete.to_numpy(float).T)
    return Band(
        label,
        complete.index.to_numpy(float),
        arrays.mean,
        arrays.low,
        arrays.high,
        complete.shape[1],
    )
