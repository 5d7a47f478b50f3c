"""The whole report: Table I, Figures 4–9, the claims checklist, the runs behind each.

:func:`build_report` writes into its output folder: report.md, report.html (self-contained),
table1.md, table1.csv, claims.csv, readings.md, readings.csv (the claims under each reading of
the paper's open choices, :mod:`mbtrpo.report.readings`), and fig4–fig9 as PNG and SVG (those
with data).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Mapping
from pathlib import Path

from mbtrpo import __version__
from mbtrpo.report.claims import (
    aggregation_claims,
    claims_table,
    learner_claims,
    planner_claims,
    table1_claims,
)
from mbtrpo.report.document import Block, Figure, Heading, Paragraph, Table, to_html, to_markdown
from mbtrpo.report.figures import FigureResult, build_figures
from mbtrpo.report.learning import task_learners
from mbtrpo.report.load import load
from mbtrpo.report.readings import READINGS_NOTE, readings_table, write_readings
from mbtrpo.report.sections import (
    configurations,
    failures,
    learner_blocks,
    notes_blocks,
    provenance,
    runs_behind,
)
from mbtrpo.report.table1 import build_table1, write_table1

LEARNER_FIGURES = {"fig8": "pothole", "fig9": "halfcheetah"}
ARTEFACTS = (
    "report.md",
    "report.html",
    "table1.md",
    "table1.csv",
    "claims.csv",
    "readings.md",
    "readings.csv",
    *(f"fig{n}.{ext}" for n in range(4, 10) for ext in ("png", "svg")),
)
"""Every file the report writes (removed before writing, so that none is left over)."""

STATISTICS = (
    "Statistics: every interval is a 95% percentile bootstrap over seeds (2000 resamples), "
    "stratified by method — each method's runs are resampled on their own, which is rliable's "
    "stratified bootstrap for one task — computed with `scipy.stats.bootstrap` because rliable "
    "1.2.0 does not work with this project's packages (it needs arch<8, which fails to import "
    "under pandas 3). With 3 seeds a group has only 10 distinct resamples: such intervals are "
    "crude and tend to be too narrow."
)


def _figure_blocks(figure: FigureResult) -> list[Block]:
    blocks: list[Block] = [Heading(figure.title)]
    if figure.png is not None and figure.svg is not None:
        blocks.append(Figure(figure.png, figure.svg, figure.caption))
    else:
        blocks.append(Paragraph(f"**Not drawn: no data.** {figure.caption}"))
    return [*blocks, *notes_blocks(figure.notes), *runs_behind(figure.selections)]


def build_report(
    results_dir: str | Path, out_dir: Path, thresholds: Mapping[str, float] | None = None
) -> Path:
    """Write the report of ``results_dir`` into ``out_dir`` and return the path of report.md.

    ``thresholds`` maps a task to the evaluation return used for time to threshold (defaults:
    see :mod:`mbtrpo.report.learning`). Raises :class:`ResultsError` when ``results_dir`` is
    not a usable results directory or holds no runs; missing artefacts only get notes.
    """
    data = load(results_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in ARTEFACTS:  # a figure whose data went away must not linger beside the report
        (out_dir / stale).unlink(missing_ok=True)
    table1 = build_table1(data)
    write_table1(table1, out_dir)
    figures = build_figures(data, out_dir)
    learners = {
        key: task_learners(data, task, thresholds or {}) for key, task in LEARNER_FIGURES.items()
    }
    claims = [
        *table1_claims(data),
        *planner_claims(data, "pothole", "Fig. 4"),
        *planner_claims(data, "halfcheetah", "Fig. 5"),
        *aggregation_claims(data),
    ]
    # The learners under both evaluation protocols: the figures and sections use the
    # deterministic one (the policy's mean action), the checklist says both.
    stochastic = dataclasses.replace(data, protocol="stochastic")
    for key, task in LEARNER_FIGURES.items():
        artefact = f"Fig. {key.removeprefix('fig')}"
        learned = learners[key]
        claims += learner_claims(learned.measures, task, artefact, learned.threshold)
        drawn = task_learners(stochastic, task, thresholds or {})
        if not drawn.empty:
            claims += learner_claims(
                drawn.measures, task, f"{artefact}, stochastic evaluation", drawn.threshold
            )
    checklist = claims_table(claims)
    checklist.to_csv(out_dir / "claims.csv", index=False)
    readings = readings_table(data)
    write_readings(readings, out_dir)

    missing = [f"Table I: {note}" for note in table1.notes]
    for figure in figures:
        missing += [f"{figure.title.split(' —')[0]}: {note}" for note in figure.notes]
    if not data.failed.empty:
        missing.append(f"{len(data.failed)} runs failed (listed at the end)")
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    blocks: list[Block] = [
        Heading("MB-TRPO reproduction report", 1),
        *provenance(data, f"mbtrpo {__version__} on {now}"),
        Heading("What is missing"),
        *(notes_blocks(missing) or [Paragraph("Nothing: every artefact has data.")]),
        Heading("The paper's claims"),
        Paragraph(
            "Each claim with the effect we measure (first named minus second, mean over seeds) "
            "and its 95% interval. Supported: the whole interval lies on the claimed side; "
            "not supported by our data: it does not (see why); no data: a side has no runs."
        ),
        Table(checklist),
        Paragraph(STATISTICS),
        Heading("The claims under each reading of the paper's open choices"),
        Paragraph(READINGS_NOTE),
        Table(readings),
        Heading("Table I — Pothole: effectiveness of the planners"),
    ]
    if table1.empty:
        blocks.append(Paragraph("**Not made: no data.**"))
    else:
        blocks.append(
            Table(
                table1.display,
                "Goals reached and steps to goal; ours: mean [95% bootstrap interval over seeds]",
            )
        )
    blocks += [*notes_blocks(table1.notes), *runs_behind(table1.selections)]
    for figure in figures:
        blocks += _figure_blocks(figure)
        if figure.key in learners:
            blocks += learner_blocks(learners[figure.key], figure.title.split(" —")[0])
    blocks += [*failures(data), *configurations(data)]

    report_md = out_dir / "report.md"
    report_md.write_text(to_markdown(blocks, out_dir))
    (out_dir / "report.html").write_text(to_html(blocks, "MB-TRPO reproduction report"))
    return report_md
