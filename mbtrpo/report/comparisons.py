"""Any experiment's comparison: every variant of every task against a baseline.

The paper's artefacts (Table I, Figures 4–9) name their methods; a user's own study does not.
For every task in the store this section takes every *variant* (:mod:`mbtrpo.report.variants`: the
method with its compared switches) with one setting of it (:func:`~mbtrpo.report.load.one_setting`)
and draws:

- learners (methods with TRPO): evaluation return against real samples (teacher's included),
  mean and 95% band over seeds; per run the final return, the mean of the last 3 evaluations and
  the area under the curve divided by its span (the curve's mean height);
- teachers alone: reward per epoch, with the mean reward per epoch and the last epoch's reward.

Each measure of each variant is compared with the baseline's (``--baseline VARIANT``; default
``trpo`` for learners and ``rs-planner`` for teachers, else the first label) by the verdict rule
of :mod:`mbtrpo.report.verdicts`, "higher is better", each task's comparisons one family; no
equivalence margin is known for a user's task, so none is tested.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mbtrpo.config.method_table import METHODS
from mbtrpo.report.figures import BAND_TEXT, _draw, _Line
from mbtrpo.report.load import ReportData, Selection, one_setting
from mbtrpo.report.series import align, band, learner_curves, teacher_metric
from mbtrpo.report.summary import mean_std_text
from mbtrpo.report.verdicts import Comparison, compare, decide, verdict_of
from mbtrpo.results.store import ResultsError

DEFAULT_BASELINES = ("trpo", "rs-planner")
PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")
PREFIX = "compare-"
"""File names of this section's figures: ``compare-<task>-learners.png`` and ``-teachers``."""


@dataclass(frozen=True)
class Measure:
    name: str
    values: dict[str, np.ndarray]
    """Per variant label: one value per run (seed)."""


@dataclass(frozen=True)
class TaskComparison:
    """One task's variants of one kind (learners or teachers) against its baseline."""

    task: str
    kind: str
    """``learners`` or ``teachers``."""
    baseline: str
    selections: dict[str, Selection]
    table: pd.DataFrame
    figure: tuple[Path, Path] | None


def variants_of(data: ReportData, task: str) -> dict[str, Selection]:
    """Every variant label of ``task``, with one setting's runs (one per seed)."""
    runs = data.runs[data.runs["task"] == task]
    labels = pd.Series([variant.label for variant in runs["variant"]], index=runs.index)
    chosen = {}
    for label in sorted(set(labels)):
        candidates = runs[labels == label]
        picked, excluded = one_setting(candidates)
        method = str(picked["method"].iloc[0])
        chosen[label] = Selection(task, method, label, picked, excluded)
    return chosen


def _learner_measures(data: ReportData, selections: dict[str, Selection]) -> list[Measure]:
    final, last3, area = {}, {}, {}
    for label, selection in selections.items():
        curves = list(learner_curves(data, selection).values())
        final[label] = np.array([c.returns[-1] for c in curves], float)
        last3[label] = np.array([c.returns[-3:].mean() for c in curves], float)
        area[label] = np.array([_mean_height(c.real_samples, c.returns) for c in curves], float)
    return [
        Measure("final evaluation return", final),
        Measure("mean of the last 3 evaluations", last3),
        Measure("area under the curve / its span", area),
    ]


def _mean_height(x: np.ndarray, y: np.ndarray) -> float:
    if len(x) < 2 or x[-1] == x[0]:
        return float(y.mean())
    return float(np.trapezoid(y, x) / (x[-1] - x[0]))


def _teacher_measures(data: ReportData, selections: dict[str, Selection]) -> list[Measure]:
    mean, last = {}, {}
    for label, selection in selections.items():
        table = teacher_metric(data, selection, "reward")
        mean[label] = table.mean(axis=0).to_numpy(float) if not table.empty else np.array([])
        last[label] = table.iloc[-1].to_numpy(float) if not table.empty else np.array([])
    return [
        Measure("reward per epoch, mean over epochs", mean),
        Measure("last epoch's reward", last),
    ]


def _cell(comparison: Comparison | None) -> str:
    if comparison is None:
        return "no data"
    verdict = verdict_of(comparison)
    if verdict == "undecided":
        verdict = f"undecided ({comparison.seeds_text()} needed)"
    return f"{comparison.format(1)} {verdict}"


def _table(measures: list[Measure], baseline: str, labels: list[str]) -> pd.DataFrame:
    """Rows: variants; per measure its mean ± std and (but the baseline's row) the comparison
    with the baseline; all comparisons of the table one family."""
    keys = [(label, m.name) for label in labels if label != baseline for m in measures]
    by_key = {m.name: m for m in measures}
    raw = [
        compare(by_key[name].values[label], by_key[name].values[baseline], True, math.nan)
        for label, name in keys
    ]
    decided = dict(zip(keys, decide(raw), strict=True))
    rows = []
    for label in labels:
        row = {"variant": label, "seeds": str(len(measures[0].values[label]))}
        for m in measures:
            row[m.name] = mean_std_text(m.values[label])
            against = f"{m.name}, − {baseline}"
            row[against] = "baseline" if label == baseline else _cell(decided[label, m.name])
        rows.append(row)
    return pd.DataFrame(rows)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def _figure(
    data: ReportData, task: str, kind: str, selections: dict[str, Selection], out: Path
) -> tuple[Path, Path] | None:
    lines = []
    for i, (label, selection) in enumerate(selections.items()):
        if kind == "learners":
            curves = learner_curves(data, selection)
            table = align({r: (c.real_samples, c.returns) for r, c in curves.items()})
        else:
            table = teacher_metric(data, selection, "reward")
        b = band(label, table)
        if b is not None:
            lines.append(_Line(b, PALETTE[i % len(PALETTE)]))
    if not lines:
        return None
    axes = (
        ("real environment samples (teacher's included)", "evaluation return")
        if kind == "learners"
        else ("epoch", "reward per epoch")
    )
    key = f"{PREFIX}{_safe(task)}-{kind}"
    return _draw(lines, key, f"{task}: {kind}, every variant", axes, out)


def _baseline(labels: list[str], asked: str | None) -> str:
    if asked is not None and asked in labels:
        return asked
    return next((name for name in DEFAULT_BASELINES if name in labels), labels[0])


def compare_variants(data: ReportData, out: Path, baseline: str | None) -> list[TaskComparison]:
    """Every task's learners and teachers, each kind against its baseline; figures into
    ``out``. ``baseline`` has been checked (:func:`check_baseline`) before anything was written;
    one that names no variant of a task's kind falls back to that kind's default."""
    for stale in [*out.glob(f"{PREFIX}*.png"), *out.glob(f"{PREFIX}*.svg")]:
        stale.unlink()
    results = []
    for task in sorted(set(data.runs["task"])):
        selections = variants_of(data, task)
        learners = {k: s for k, s in selections.items() if _is_learner(s)}
        teachers = {k: s for k, s in selections.items() if not _is_learner(s)}
        for kind, group in (("learners", learners), ("teachers", teachers)):
            if not group:
                continue
            labels = list(group)
            base = _baseline(labels, baseline)
            measures = (
                _learner_measures(data, group)
                if kind == "learners"
                else _teacher_measures(data, group)
            )
            table = _table(measures, base, labels)
            figure = _figure(data, task, kind, group, out)
            results.append(TaskComparison(task, kind, base, group, table, figure))
    return results


def _is_learner(selection: Selection) -> bool:
    return METHODS[selection.method].learner


def check_baseline(data: ReportData, baseline: str | None) -> None:
    """:class:`ResultsError` (one line) when ``baseline`` names no variant of ``data``."""
    if baseline is None:
        return
    labels = {variant.label for variant in data.runs["variant"]}
    if baseline not in labels:
        known = ", ".join(sorted(labels))
        raise ResultsError(f"--baseline {baseline!r}: no variant of that name; variants: {known}")


def check_thresholds(data: ReportData, thresholds: Mapping[str, float]) -> None:
    """:class:`ResultsError` (one line) when a ``--threshold`` names a task with no runs in
    ``data``: a misspelt task would otherwise leave the default threshold in silence."""
    tasks = set(data.runs["task"])
    for task in thresholds:
        if task not in tasks:
            known = ", ".join(sorted(tasks))
            raise ResultsError(f"--threshold {task}=...: no runs of task {task!r}; tasks: {known}")


COMPARISONS_NOTE = (
    "Every task's variants (a method with its compared switches, one setting each), learners "
    "and teachers apart, each against a baseline (`mbtrpo report --baseline VARIANT`): per "
    "variant the mean ± std over seeds of each measure, and its difference from the baseline "
    "(mean over seeds [Welch 95% confidence interval]) with a verdict by the checklist's rule "
    "('higher is better'; each table one Holm–Bonferroni family; no equivalence margin is known "
    f"for an arbitrary task, so none is tested). Curves: {BAND_TEXT}"
)
