"""The whole report: Table I, Figures 4–9, the claims checklist, the runs behind each.

:func:`build_report` writes into its output folder: report.md, report.html (self-contained),
table1.md, table1.csv, claims.csv, readings.md, readings.csv (the claims under each reading of
the paper's open choices, :mod:`mbtrpo.report.readings`), table1_readings.md and .csv (Table I
under each reading beside the paper's, :mod:`mbtrpo.report.table1_readings`), inheritance.csv
(what the clone inherited, :mod:`mbtrpo.report.inheritance`), gaits.csv (how the learners
end, :mod:`mbtrpo.report.gaits`), fig4–fig9 as PNG
and SVG (those with data), and the marker :data:`REPORT_MARKER` that says the folder is a report's.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

from mbtrpo import __version__
from mbtrpo.report.claim import Claim, claims_table, judged, margins_used
from mbtrpo.report.claims import aggregation_claims, learner_claims, planner_claims, table1_claims
from mbtrpo.report.comparisons import (
    TaskComparison,
    check_baseline,
    check_thresholds,
    compare_variants,
    comparison_blocks,
)
from mbtrpo.report.document import Block, Figure, Heading, Paragraph, Table, to_html, to_markdown
from mbtrpo.report.family import ReportFamily
from mbtrpo.report.figures import FigureResult, build_figures
from mbtrpo.report.gaits import gait_blocks, gait_groups, write_gaits
from mbtrpo.report.inheritance import inheritance, write_inheritance
from mbtrpo.report.inheritance_tables import inheritance_blocks
from mbtrpo.report.learning import TaskLearners, task_learners
from mbtrpo.report.load import ReportData, load
from mbtrpo.report.readings import READINGS_NOTE, readings_table, shown, write_readings
from mbtrpo.report.sections import (
    configurations,
    failures,
    learner_blocks,
    notes_blocks,
    provenance,
    runs_behind,
)
from mbtrpo.report.table1 import build_table1, write_table1
from mbtrpo.report.table1_readings import (
    TABLE1_READINGS_NOTE,
    shown_table1_by_reading,
    table1_by_reading,
    write_table1_readings,
)
from mbtrpo.report.verdicts import ALPHA, MIN_SEEDS, TRIM

LEARNER_FIGURES = {"fig8": "pothole", "fig9": "halfcheetah"}
REPORT_FILES = (
    "report.md",
    "report.html",
    "table1.md",
    "table1.csv",
    "claims.csv",
    "readings.md",
    "readings.csv",
    "table1_readings.md",
    "table1_readings.csv",
    "inheritance.csv",
    "gaits.csv",
    *(f"fig{n}.{ext}" for n in range(4, 10) for ext in ("png", "svg")),
)
"""Every file the report writes (removed before writing, so that none is left over)."""
REPORT_MARKER = ".mbtrpo-report"
"""Written into every report folder: its report files are the report's to replace. A folder
with files but without it is someone else's, and ``mbtrpo report --out`` refuses it
(:func:`mbtrpo.report.command.check_out`): the report never overwrites files it did not write."""
MARKER_TEXT = "A report of `mbtrpo report`: the next report written here replaces its files.\n"

STATISTICS = (
    "Descriptive intervals (Table I's means and ratios, the figures' bands, the learner "
    "aggregates) are 95% percentile bootstraps over seeds (2000 resamples), stratified by "
    "method, computed with `scipy.stats.bootstrap` (rliable 1.2.0 does not work with this "
    "project's packages). With 3 seeds a group has only 10 distinct resamples: such intervals "
    "are crude and too narrow, which is why they decide no verdict."
)
PAPER_SEEDS = {"Table I": 3, "Fig. 4": 3, "Fig. 5": 3, "Fig. 6": 3, "Fig. 7": 3}
"""Agents the paper averages per artefact where it says (Figures 8 and 9: 10); planners' 3 is
what this project's planner figures use."""
PAPER_LEARNER_SEEDS = 10


def verdict_method(claims: list[Claim], tests: int) -> str:
    """The methods paragraph: how the report's verdicts are decided and what they risk
    (``tests``: the report's family, :mod:`mbtrpo.report.family`)."""
    below = sorted(
        {
            c.artefact
            for c in claims
            if c.effect is not None
            and min(c.effect.counts) < PAPER_SEEDS.get(c.artefact, PAPER_LEARNER_SEEDS)
        }
    )
    margins = "; ".join(margins_used(claims)) or "none"
    return (
        "How verdicts are decided: seeds are the unit (one value per run), and groups are "
        f"compared by their interquartile means (IQM: {TRIM:g} trimmed from each end, so that "
        "no single catastrophic run decides). Each effect is tested by Yuen's test of trimmed "
        "means (Welch's unequal-variance t-test on the trimmed means with winsorized "
        "variances, two-sided, α/2 per side: `supported` on the claimed side, `opposite` on "
        "the other) and by an equivalence test (two one-sided Yuen tests, TOST) against the "
        "claim's margin (`equivalent`: no effect as large as the margin; where both reject, "
        "the difference's verdict stands, said to be within the margin: real, but too small "
        "to matter). Every test of the report — the checklist, the readings table and the "
        f"variants' tables, {tests} distinct tests — is one family, Holm–Bonferroni at "
        f"α = {ALPHA:g}: the chance that any verdict of the report is a false `supported`, "
        f"`opposite` or `equivalent` is at most {ALPHA:g}, and a comparison shown in several "
        "tables is one test with one verdict. `undecided`: neither test rejects, with the "
        "seeds per group the test would need for 80% power at the observed effect and spread "
        "at the report's Bonferroni level α / m (Holm's threshold is never lower, so that many "
        f"suffice); `too few seeds`: fewer than {MIN_SEEDS} runs in a group. Computed with "
        "scipy (`ttest_ind(trim=...)`) and statsmodels (`TTestIndPower`; Holm as "
        "`multipletests`); `claims.csv` has n, raw and adjusted p per claim. Why not plain "
        "means and Welch's test: at ten seeds a group with rare catastrophic evaluations "
        "against a tight group of the same mean is called different about 36% of the time "
        "(docs/report.md). Margins: "
        f"{margins}. Below the paper's seed count (3 per planner artefact, 10 agents in "
        f"Figures 8 and 9): {', '.join(below) or 'none'}."
    )


CHECKLIST_SHOWN = ["claim (paper)", "where", "measured effect", "effect [95% CI]"]
CHECKLIST_SHOWN += ["difference of means", "P(first > second) [95% CI]", "n", "verdict", "why"]
"""The checklist's columns in report.md and .html (claims.csv has all)."""


def _checklist(
    data: ReportData, learners: Mapping[str, TaskLearners], thresholds: Mapping[str, float]
) -> list[Claim]:
    """The paper's claims, judged (by the report's family while one is active)."""
    claims = [
        *table1_claims(data),
        *planner_claims(data, "pothole", "Fig. 4"),
        *planner_claims(data, "halfcheetah", "Fig. 5"),
        *aggregation_claims(data),
    ]
    # The learners under both evaluation protocols: the figures and sections use the
    # deterministic one (the policy's mean action), the checklist says both.
    stochastic = data.restricted(data.runs, "stochastic")
    for key, task in LEARNER_FIGURES.items():
        artefact = f"Fig. {key.removeprefix('fig')}"
        learned = learners[key]
        claims += learner_claims(learned.measures, task, artefact, learned.threshold)
        drawn = task_learners(stochastic, task, thresholds)
        if not drawn.empty:
            claims += learner_claims(
                drawn.measures, task, f"{artefact}, stochastic evaluation", drawn.threshold
            )
    return judged(claims)


def _figure_blocks(figure: FigureResult) -> list[Block]:
    blocks: list[Block] = [Heading(figure.title)]
    if figure.png is not None and figure.svg is not None:
        blocks.append(Figure(figure.png, figure.svg, figure.caption))
    else:
        blocks.append(Paragraph(f"**Not drawn: no data.** {figure.caption}"))
    return [*blocks, *notes_blocks(figure.notes), *runs_behind(figure.selections)]


PAPER_TASKS = ("pothole", "halfcheetah")
"""The tasks of the paper's artefacts: a store with none of them gets a report of its own."""

OWN_REPORT_NOTE = (
    "No run of the paper's tasks (pothole, halfcheetah) is in this store: the report leads with "
    "its own comparisons and leaves out the paper's claims checklist, Table I, Figures 4–9 and "
    "what of them is missing (`mbtrpo report --paper` adds them)."
)


def build_report(
    results_dir: str | Path,
    out_dir: Path,
    thresholds: Mapping[str, float] | None = None,
    baseline: str | None = None,
    paper: bool | None = None,
    crossings_held: int | None = None,
) -> Path:
    """Write the report of ``results_dir`` into ``out_dir`` and return the path of report.md.

    ``thresholds`` maps a task to the evaluation return used for time to threshold (defaults:
    see :mod:`mbtrpo.report.learning`); ``baseline`` is the variant every variant is compared
    with in the section for any experiment (:mod:`mbtrpo.report.comparisons`; a method's name
    matches its variant whatever task options all its runs share). ``paper``: whether the
    paper's artefacts (the checklist, Table I, Figures 4–9, what of them is missing) are in the
    report; None: where the store has runs of the paper's tasks (:data:`PAPER_TASKS`), else
    the report leads with the store's own comparisons.
    Raises :class:`ResultsError` when ``results_dir`` is not a usable results directory or
    holds no runs, or when ``baseline`` names no variant; missing artefacts only get notes.
    The caller chooses ``out_dir``: its report files (:data:`REPORT_FILES`) are replaced, and
    :data:`REPORT_MARKER` is written (``mbtrpo report`` checks the folder first).
    ``crossings_held``: evaluations a return must hold a threshold to have reached it (default
    :attr:`ReportData.crossings_held`; 1: the first crossing).
    """
    data = load(results_dir)
    if crossings_held is not None:
        data = dataclasses.replace(data, crossings_held=crossings_held)
    check_baseline(data, baseline)
    check_thresholds(data, thresholds or {})
    if paper is None:
        tasks = {*data.runs["task"], *data.failed.get("task", [])}
        paper = bool(tasks & set(PAPER_TASKS))
    _prepare(out_dir)
    given = thresholds or {}
    learners = (
        {key: task_learners(data, task, given) for key, task in LEARNER_FIGURES.items()}
        if paper
        else {}
    )
    family = ReportFamily()
    claims, readings, compared = _decided(
        family, data, learners, given, paper, out_dir, baseline, thresholds
    )
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    title = "MB-TRPO reproduction report" if paper else "mbtrpo report"
    blocks: list[Block] = [Heading(title, 1), *provenance(data, f"mbtrpo {__version__} on {now}")]
    inherited = inheritance(data)
    write_inheritance(inherited, out_dir)
    gaits = gait_groups(data)
    write_gaits(gaits, out_dir)
    comparisons = comparison_blocks(compared)
    if paper:
        assert readings is not None
        blocks += _paper_blocks(data, out_dir, learners, claims, readings, family.tests)
        blocks += [*inheritance_blocks(inherited), *gait_blocks(gaits), *comparisons]
    else:
        failed = [f"{len(data.failed)} runs failed (listed at the end)"] if len(data.failed) else []
        blocks += [Paragraph(OWN_REPORT_NOTE), *notes_blocks(failed)]
        blocks += [*comparisons, *inheritance_blocks(inherited), *gait_blocks(gaits)]
    blocks += [*failures(data), *configurations(data)]

    report_md = out_dir / "report.md"
    report_md.write_text(to_markdown(blocks, out_dir))
    (out_dir / "report.html").write_text(to_html(blocks, title))
    return report_md


def _prepare(out_dir: Path) -> None:
    """``out_dir`` made, marked as a report's folder, and emptied of the report's files: a
    figure whose data went away must not linger beside the report."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / REPORT_MARKER).write_text(MARKER_TEXT)
    for stale in REPORT_FILES:
        (out_dir / stale).unlink(missing_ok=True)


def _decided(
    family: ReportFamily,
    data: ReportData,
    learners: Mapping[str, TaskLearners],
    given: Mapping[str, float],
    paper: bool,
    out_dir: Path,
    baseline: str | None,
    thresholds: Mapping[str, float] | None,
) -> tuple[list[Claim], pd.DataFrame | None, list[TaskComparison]]:
    """The checklist's claims and the readings (with ``paper``), and every variant compared,
    decided as one family of tests (:mod:`mbtrpo.report.family`): the tables are built once to
    collect their tests, then again to be decided by them."""
    with family.collecting():
        if paper:
            _checklist(data, learners, given)
            readings_table(data)
        compare_variants(data, None, baseline, thresholds)
    family.close()
    with family.deciding():
        claims = _checklist(data, learners, given) if paper else []
        readings = readings_table(data) if paper else None
        compared = compare_variants(data, out_dir, baseline, thresholds)
    return claims, readings, compared


def _paper_blocks(
    data: ReportData,
    out_dir: Path,
    learners: Mapping[str, TaskLearners],
    claims: list[Claim],
    readings: pd.DataFrame,
    tests: int,
) -> list[Block]:
    """The paper's artefacts: what of them is missing, the claims checklist (``claims``, as
    decided), the readings (``readings``), Table I and Figures 4–9 (their files written into
    ``out_dir``); ``tests``: the report's family."""
    table1 = build_table1(data)
    write_table1(table1, out_dir)
    figures = build_figures(data, out_dir)
    checklist = claims_table(claims)
    checklist.to_csv(out_dir / "claims.csv", index=False)
    write_readings(readings, out_dir)
    table1_readings = table1_by_reading(data)
    write_table1_readings(table1_readings, out_dir)

    missing = [f"Table I: {note}" for note in table1.notes]
    for figure in figures:
        missing += [f"{figure.title.split(' —')[0]}: {note}" for note in figure.notes]
    if not data.failed.empty:
        missing.append(f"{len(data.failed)} runs failed (listed at the end)")
    blocks: list[Block] = [
        Heading("What is missing"),
        *(notes_blocks(missing) or [Paragraph("Nothing: every artefact has data.")]),
        Heading("The paper's claims"),
        Paragraph(
            "Each claim with the effect we measure (first named minus second, interquartile "
            "mean over seeds), its Yuen 95% confidence interval and its verdict (see why; "
            "`claims.csv` has every p-value)."
        ),
        Table(checklist[CHECKLIST_SHOWN]),
        Paragraph(verdict_method(claims, tests)),
        Paragraph(STATISTICS),
        Heading("The claims under each reading of the paper's open choices"),
        Paragraph(READINGS_NOTE),
        Table(shown(readings)),
        Heading("Table I — Pothole: effectiveness of the planners"),
    ]
    if table1.empty:
        blocks.append(Paragraph("**Not made: no data.**"))
    else:
        blocks.append(
            Table(
                table1.display,
                "Goals reached and steps to goal; ours: mean [95% bootstrap interval over seeds; "
                "the goals' ratio: Fieller's interval]",
            )
        )
    blocks += [*notes_blocks(table1.notes), *runs_behind(table1.selections)]
    if not table1_readings.empty:
        blocks += [
            Heading("Table I under each reading of the paper's open choices", 3),
            Paragraph(TABLE1_READINGS_NOTE),
            Table(shown_table1_by_reading(table1_readings)),
        ]
    for figure in figures:
        blocks += _figure_blocks(figure)
        if figure.key in learners:
            blocks += learner_blocks(learners[figure.key], figure.title.split(" —")[0])
    return blocks
