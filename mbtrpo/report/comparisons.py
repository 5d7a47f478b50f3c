"""Any experiment's comparison: every variant of every task against a baseline.

The paper's artefacts (Table I, Figures 4–9) name their methods; a user's own study does not.
For every task in the store this section takes every *variant* (:mod:`mbtrpo.report.variants`: the
method with its compared switches) with one setting of it (:func:`~mbtrpo.report.load.one_setting`)
and draws:

- learners (methods with TRPO): evaluation return against real samples (teacher's included),
  mean and 95% band over seeds, and per run two tables of measures. The first holds the learner
  claims of Figures 8 and 9, each measured as the checklist measures it
  (:func:`mbtrpo.report.learning.run_measures`):
  the jumpstart (the first evaluation return), the time to the task's threshold (real samples,
  teacher's included; a run that never reaches it counts its last sample count; fewer is
  better) and the asymptote (the median of the last 3 evaluations). The second holds the final
  return and the area under the curve divided by its span (the curve's mean height);
- teachers alone: reward per epoch, with the mean reward per epoch and the last epoch's reward.

Each measure of each variant is compared with the baseline's (``--baseline VARIANT``; default
``trpo`` for learners and ``rs-planner`` for teachers, else the first label; a name matches a
variant whatever task options all of them share, and the report says which baseline it took
and why: :mod:`mbtrpo.report.baseline`) by the verdict rule
of :mod:`mbtrpo.report.verdicts` ("higher is better", but "fewer is better" for the time to the
threshold, whose verdicts censored runs could overturn are left undecided as in the checklist,
:class:`mbtrpo.report.claim.Claim`), each table one Holm family, or in a report the report's
(:mod:`mbtrpo.report.family`); the checklist's margins where it has the quantity (jumpstart,
asymptote, time to threshold on Pothole and HalfCheetah); no equivalence margin is known for a
user's task, so none is tested there. The threshold is the one the checklist uses for the
task's Figure 8 or 9 (:func:`mbtrpo.report.learning.task_learners`: given, Pothole's 50, or
HalfCheetah's midpoint), for another task only a ``--threshold`` given for it; without one the
time to the threshold is left out.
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
from mbtrpo.report import baseline as baselines
from mbtrpo.report.claim import (
    NO_DATA,
    NO_MARGIN,
    UNDECIDED,
    Claim,
    improvement_text,
    judged,
    margin_for,
    verdict_text,
)
from mbtrpo.report.document import Block, Figure, Heading, Paragraph, Table
from mbtrpo.report.figures import BAND_TEXT, _draw, _Line
from mbtrpo.report.learning import FINAL_POINTS, run_measures, task_learners
from mbtrpo.report.load import ReportData, Selection, one_setting
from mbtrpo.report.sections import runs_behind
from mbtrpo.report.series import align, band, learner_curves, teacher_metric
from mbtrpo.report.summary import mean_std_text
from mbtrpo.report.survival import compare_times
from mbtrpo.report.variants import Variant
from mbtrpo.report.verdicts import Margin, compare
from mbtrpo.results.store import ResultsError

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")
PREFIX = "compare-"
"""File names of this section's figures: ``compare-<task>-learners.png`` and ``-teachers``."""
JUMPSTART = "jumpstart (first evaluation return)"
ASYMPTOTE = f"asymptote (median of the last {FINAL_POINTS} evaluations)"
ASYMPTOTE_MEAN = f"asymptote, secondary (mean of the last {FINAL_POINTS} evaluations)"
FINAL = "final evaluation return"
AREA = "area under the curve / its span"


def time_measure(threshold: float) -> str:
    """The name (and column) of the time to ``threshold``: real samples, teacher's included."""
    return f"real samples to {threshold:g} (fewer is better)"


def own_time_measure(threshold: float) -> str:
    """The name (and column) of the time to ``threshold`` on the learner's own TRPO steps."""
    return f"TRPO steps to {threshold:g} (fewer is better)"


@dataclass(frozen=True)
class Measure:
    name: str
    values: dict[str, np.ndarray]
    """Per variant label: one value per run (seed)."""
    higher_is_better: bool = True
    reached: dict[str, np.ndarray] | None = None
    """For a time to a threshold: per variant label, whether each run reached it (the others
    count their last sample count)."""
    margin: Margin = NO_MARGIN
    """The equivalence margin: the checklist's for the same quantity (so that a comparison
    shown in both is one test, :mod:`mbtrpo.report.family`), NaN for a measure it has not."""


@dataclass(frozen=True)
class ComparisonTable:
    """One table of a task's variants (one Holm family, or part of the report's)."""

    caption: str
    frame: pd.DataFrame
    judged: dict[tuple[str, str], Claim]
    """Per (variant label, measure name), but the baseline's: its comparison with the baseline,
    as judged in this table's family (the effect is the variant's mean minus the baseline's)."""


@dataclass(frozen=True)
class TaskComparison:
    """One task's variants of one kind (learners or teachers) against its baseline."""

    task: str
    kind: str
    """``learners`` or ``teachers``."""
    baseline: str
    selections: dict[str, Selection]
    tables: tuple[ComparisonTable, ...]
    figure: tuple[Path, Path] | None
    threshold: float = math.nan
    """Learners: the evaluation return of the time to the threshold (NaN: none, left out)."""
    baseline_why: str = ""
    """Why ``baseline`` was taken (:func:`mbtrpo.report.baseline.choose_baseline`)."""

    @property
    def table(self) -> pd.DataFrame:
        """Every table's columns side by side, one row per variant."""
        first, *others = [t.frame for t in self.tables]
        rest = [frame.drop(columns=["variant", "seeds"]) for frame in others]
        return pd.concat([first, *rest], axis=1)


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


def figure_threshold(data: ReportData, task: str, given: Mapping[str, float]) -> float:
    """The threshold of ``task``'s time to threshold: the checklist's for a task of Figures 8–9
    (:func:`~mbtrpo.report.learning.task_learners`), else ``given``'s; NaN without one."""
    from mbtrpo.report.build import LEARNER_FIGURES  # build imports this module

    if task in LEARNER_FIGURES.values():
        return float(task_learners(data, task, given).threshold)
    return float(given.get(task, math.nan))


def _learner_measures(
    data: ReportData, task: str, selections: dict[str, Selection], threshold: float
) -> tuple[list[Measure], list[Measure]]:
    """The measures of Figures 8 and 9 (the checklist's own, :func:`run_measures`) and the
    curve's others."""
    measured = {label: run_measures(data, s, threshold) for label, s in selections.items()}
    final, area = {}, {}
    for label, m in measured.items():
        curves = list(m.curves.values())
        final[label] = np.array([c.returns[-1] for c in curves], float)
        area[label] = np.array([_mean_height(c.real_samples, c.returns) for c in curves], float)
    returns = margin_for("return", task)
    figure8 = [Measure(JUMPSTART, {k: m.start for k, m in measured.items()}, margin=returns)]
    if math.isfinite(threshold):
        reached = {k: m.reached for k, m in measured.items()}
        times = {k: m.time_to_threshold for k, m in measured.items()}
        own = {k: m.learner_time_to_threshold for k, m in measured.items()}
        figure8.append(Measure(time_measure(threshold), times, False, reached))
        figure8.append(Measure(own_time_measure(threshold), own, False, reached))
    figure8.append(Measure(ASYMPTOTE, {k: m.final for k, m in measured.items()}, margin=returns))
    secondary = Measure(ASYMPTOTE_MEAN, {k: m.final_mean for k, m in measured.items()})
    return figure8, [Measure(FINAL, final), secondary, Measure(AREA, area)]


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


def _claim(measure: Measure, label: str, baseline: str) -> Claim:
    """``label``'s measure against the baseline's, as the checklist judges a claim: a time to a
    threshold by the log-rank test (:mod:`mbtrpo.report.survival`), which no run of either
    reaching leaves without data."""
    first, second = measure.values[label], measure.values[baseline]
    higher = measure.higher_is_better
    if measure.reached is None:
        effect = compare(first, second, higher, measure.margin.value)
        return Claim("", "", measure.name, effect, higher, measure.margin)
    ours, theirs = measure.reached[label], measure.reached[baseline]
    if not ours.any() and not theirs.any():
        return Claim("", "", measure.name, None, higher, note="no run of either reached it")
    effect = compare_times(first, ours, second, theirs, sooner_is_claimed=not higher)
    return Claim("", "", measure.name, effect, higher, NO_MARGIN)


def _cell(claim: Claim, digits: int) -> str:
    effect = claim.effect
    if effect is None:
        return f"{NO_DATA} ({claim.note})" if claim.note else NO_DATA
    if claim.censored:
        verdict = f"{UNDECIDED} (runs that never reached it leave it open)"
    else:
        verdict = verdict_text(claim)
    return f"{effect.format(digits)} {verdict}{improvement_text(claim)}"


def _value(measure: Measure, label: str) -> str:
    """The variant's mean ± std; for a time, with the runs that reached the threshold."""
    values = measure.values[label]
    if measure.reached is None:
        return mean_std_text(values)
    if len(values) == 0:
        return "–"
    spread = f" ± {values.std(ddof=1):,.0f}" if len(values) > 1 else ""
    reached = measure.reached[label]
    note = "" if reached.all() else "; the others count their last sample count"
    return f"{values.mean():,.0f}{spread} ({int(reached.sum())}/{len(reached)} reached{note})"


def _table(
    measures: list[Measure], baseline: str, labels: list[str], caption: str = ""
) -> ComparisonTable:
    """Rows: variants; per measure its mean ± std and (but the baseline's row) the comparison
    with the baseline; all comparisons of the table one family."""
    keys = [(label, m.name) for label in labels if label != baseline for m in measures]
    by_key = {m.name: m for m in measures}
    claims = judged([_claim(by_key[name], label, baseline) for label, name in keys])
    decided = dict(zip(keys, claims, strict=True))
    rows = []
    for label in labels:
        row = {"variant": label, "seeds": str(len(measures[0].values[label]))}
        for m in measures:
            row[m.name] = _value(m, label)
            digits = 1 if m.reached is None else 0
            cell = "baseline" if label == baseline else _cell(decided[label, m.name], digits)
            row[f"{m.name}, − {baseline}"] = cell
        rows.append(row)
    return ComparisonTable(caption, pd.DataFrame(rows), decided)


def _learner_tables(
    data: ReportData, task: str, group: dict[str, Selection], base: str, threshold: float
) -> tuple[ComparisonTable, ...]:
    figure8, others = _learner_measures(data, task, group, threshold)
    time = (
        f"the time to threshold {threshold:g}, reached and held for "
        f"{data.crossings_held} evaluations, on both axes (real samples, teacher's included, "
        "and the learner's own TRPO steps; fewer is better; a run that never reaches it is "
        "censored at its last sample count and the verdict is a log-rank test's)"
        if math.isfinite(threshold)
        else "no time to threshold (no threshold known for this task: `--threshold`)"
    )
    labels = list(group)
    return (
        _table(
            figure8,
            base,
            labels,
            "The learner claims of Figures 8 and 9 per variant: the jumpstart (first evaluation "
            f"return), {time} and the asymptote (median of the last {FINAL_POINTS} "
            "evaluations, the primary endpoint)",
        ),
        _table(
            others,
            base,
            labels,
            "The curve's other measures: the final evaluation return and the area under the "
            "curve divided by its span",
        ),
    )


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


def _groups(data: ReportData) -> list[tuple[str, str, dict[str, Selection]]]:
    """Per task (sorted) its learners' and its teachers' variants: (task, kind, selections)."""
    found = []
    for task in sorted(set(data.runs["task"])):
        selections = variants_of(data, task)
        for kind in ("learners", "teachers"):
            chosen = {k: s for k, s in selections.items() if _is_learner(s) == (kind == "learners")}
            if chosen:
                found.append((task, kind, chosen))
    return found


def _variants(selections: dict[str, Selection]) -> dict[str, Variant]:
    return {label: s.runs["variant"].iloc[0] for label, s in selections.items()}


def compare_variants(
    data: ReportData,
    out: Path | None,
    baseline: str | None,
    thresholds: Mapping[str, float] | None = None,
) -> list[TaskComparison]:
    """Every task's learners and teachers, each kind against its baseline; figures into
    ``out`` (None: no figures, for the report's first pass, :mod:`mbtrpo.report.family`).
    ``baseline`` has been checked (:func:`check_baseline`) before anything was written;
    one that names no variant of a task's kind falls back to that kind's default.
    ``thresholds``: the ``--threshold`` values (:func:`figure_threshold`)."""
    if out is not None:
        for stale in [*out.glob(f"{PREFIX}*.png"), *out.glob(f"{PREFIX}*.svg")]:
            stale.unlink()
    results = []
    for task, kind, chosen in _groups(data):
        base, why = baselines.choose_baseline(_variants(chosen), baseline, kind, task)
        figure = _figure(data, task, kind, chosen, out) if out is not None else None
        if kind == "learners":
            threshold = figure_threshold(data, task, thresholds or {})
            tables = _learner_tables(data, task, chosen, base, threshold)
            results.append(TaskComparison(task, kind, base, chosen, tables, figure, threshold, why))
        else:
            table = _table(_teacher_measures(data, chosen), base, list(chosen))
            results.append(
                TaskComparison(task, kind, base, chosen, (table,), figure, baseline_why=why)
            )
    return results


def _is_learner(selection: Selection) -> bool:
    return METHODS[selection.method].learner


def check_baseline(data: ReportData, baseline: str | None) -> None:
    """:class:`ResultsError` (one line) when ``baseline`` names no variant of ``data``
    (:func:`mbtrpo.report.baseline.check_baseline`)."""
    if baseline is not None:
        baselines.check_baseline([_variants(chosen) for *_, chosen in _groups(data)], baseline)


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
    "(interquartile mean over seeds [Yuen 95% confidence interval]) with a verdict by the "
    "report's rule ('higher is better', but 'fewer is better' for the time to a threshold; "
    "the checklist's equivalence margins on Pothole and HalfCheetah, none on another task; "
    "`(within ±m)` where a supported or opposite difference is also inside the margin m: "
    "real, but too small to matter), then P(better): the chance that a run of the variant "
    "does better than one of the baseline (rliable's probability of improvement over all "
    "pairs of their runs, a tie counting half), which says more than the IQM where a group "
    "is bimodal; none for a time, whose censored runs have no order. "
    "Every test here is in the report's one Holm–Bonferroni family, with the checklist's and "
    "the readings': a comparison shown in several tables is one test with one verdict. "
    "Learners have two tables: the learner claims of Figures 8 and 9 per variant (jumpstart, "
    "time to the threshold the checklist uses for the task, asymptote as the median of the last 3 "
    "evaluations, measured as the checklist measures them), then the final return, the mean "
    "of the last 3 evaluations (a secondary endpoint) and the area under the curve; teachers "
    f"one table. Curves: {BAND_TEXT}"
)


def comparison_blocks(comparisons: list[TaskComparison]) -> list[Block]:
    """The section for any experiment: per task and kind, its figure and its tables."""
    blocks: list[Block] = [
        Heading("Every variant against a baseline (any experiment)"),
        Paragraph(COMPARISONS_NOTE),
    ]
    for c in comparisons:
        blocks.append(Heading(f"{c.task}: {c.kind} against {c.baseline}", 3))
        blocks.append(Paragraph(f"Baseline: {c.baseline}, {c.baseline_why}."))
        if c.figure is not None:
            blocks.append(Figure(c.figure[0], c.figure[1], f"{c.task}: {c.kind}"))
        blocks += [Table(t.frame, t.caption) for t in c.tables]
        blocks += runs_behind(list(c.selections.values()))
    return blocks
