"""The paper's claims under every reading of its open choices: ``readings.md``.

A *reading* is one way of filling in what the paper leaves open (the documentation's page "What
depends on the choices the paper leaves open" lists them): the
task options a run was made with (Pothole: layout, pothole contact, reward), the re-planning of
Algorithm 1 (``effective_action.replanning``) and the learner's evaluation protocol. Each reading
found in the results is judged on its own: the runs made under it, with those switches then
treated as defaults, go through the same claims as the report's checklist
(:mod:`mbtrpo.report.claims`). A method without a switch takes part in every reading of that
switch (random shooting has no re-planning, so the fresh-set reading compares the fresh-set
effective-action planner with the same random-shooting runs as the default does). The
stochastic evaluation protocol is a reading of the learner runs made under the default
options.

Rows are claims, columns readings; a claim with no data under any reading, and a reading with
no data for any claim, are left out.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from mbtrpo.config.sections import EffectiveActionConfig
from mbtrpo.report.claim import NO_DATA, Claim, improvement_text, judged, verdict_text
from mbtrpo.report.claims import learner_claims, planner_claims, table1_claims
from mbtrpo.report.document import write_titled_table
from mbtrpo.report.learning import task_learners
from mbtrpo.report.load import ReportData
from mbtrpo.report.transfer_metrics import PROTOCOL_COLUMNS, Protocol
from mbtrpo.report.variants import options_in_words

DEFAULT_REPLANNING = EffectiveActionConfig().replanning
LEARNER_ARTEFACTS = ("Fig. 8", "Fig. 9")
NOT_APPLICABLE = "–"
NO_OPTIONS = json.dumps({})


@dataclass(frozen=True)
class Reading:
    """One reading: the task options (as canonical JSON), the re-planning and the protocol."""

    task_options: str = NO_OPTIONS
    replanning: str = DEFAULT_REPLANNING
    protocol: Protocol = "deterministic"

    @property
    def name(self) -> str:
        """The reading in words; ``default`` when every choice is the project's default."""
        words = []
        options = json.loads(self.task_options)
        if options:
            words.append(options_in_words(options))
        if self.replanning != DEFAULT_REPLANNING:
            words.append(f"{self.replanning} re-planning")
        if self.protocol != "deterministic":
            words.append(f"{self.protocol} evaluation")
        return ", ".join(words) or "default"


def readings_in(data: ReportData) -> list[Reading]:
    """Every reading some finished run was made under, the default first."""
    found = {Reading()}
    for options, variant in zip(data.runs["task_options"], data.runs["variant"], strict=True):
        found.add(Reading(str(options), variant.replanning or DEFAULT_REPLANNING))
    column = PROTOCOL_COLUMNS["stochastic"]
    if column in data.curves and data.curves[column].notna().any():
        found.add(Reading(protocol="stochastic"))
    return sorted(found, key=lambda r: (r != Reading(), r.protocol, r.replanning, r.task_options))


def under(data: ReportData, reading: Reading) -> ReportData:
    """``data`` reduced to the runs made under ``reading``, its switches shown as defaults."""
    runs = data.runs
    keep = (runs["task_options"] == reading.task_options) & pd.Series(
        [v.replanning in (None, reading.replanning) for v in runs["variant"]], index=runs.index
    )
    kept = runs[keep].copy()
    kept["variant"] = pd.Series(
        [
            dataclasses.replace(
                v,
                task_options=None,
                replanning=None if v.replanning is None else DEFAULT_REPLANNING,
            )
            for v in kept["variant"]
        ],
        index=kept.index,
        dtype=object,
    )
    return data.restricted(kept, reading.protocol)


def claims_under(data: ReportData) -> list[Claim]:
    """The Pothole and HalfCheetah claims the readings can move (Table I, Figs 4, 5, 7, 8, 9)."""
    claims = [
        *table1_claims(data),
        *planner_claims(data, "pothole", "Fig. 4"),
        *planner_claims(data, "halfcheetah", "Fig. 5"),
    ]
    for task, artefact in (("pothole", "Fig. 8"), ("halfcheetah", "Fig. 9")):
        learners = task_learners(data, task, {})
        claims += learner_claims(learners.measures, task, artefact, learners.threshold)
    return claims


def _cell(claim: Claim) -> str:
    """``effect [95% CI] verdict; P(better) p``; an undecided cell adds the seeds 80% power would
    need, and a supported or opposite one ``(within ±m)`` where the difference is also inside the
    margin; a time to a threshold has no P(better) (:func:`.claim.improvement_text`)."""
    if claim.verdict == NO_DATA or claim.effect is None:
        return "no data"
    digits = 2 if abs(claim.effect.estimate) < 1 else 1
    return f"{claim.effect.format(digits)} {verdict_text(claim)}{improvement_text(claim)}"


def _judged_together(by_reading: list[list[Claim]], applies: list[list[bool]]) -> list[list[Claim]]:
    """Every cell that applies, judged as one family (the report's, while one is active)."""
    cells = [(c, row) for c, claims in enumerate(by_reading) for row in range(len(claims))]
    cells = [(c, row) for c, row in cells if applies[c][row]]
    decided = judged([by_reading[c][row] for c, row in cells])
    result = [list(claims) for claims in by_reading]
    for (c, row), claim in zip(cells, decided, strict=True):
        result[c][row] = claim
    return result


def readings_table(data: ReportData) -> pd.DataFrame:
    """Rows: the paper's claims (with where and what is measured); columns: the readings;
    cells: ``effect [95% CI] verdict`` (:mod:`mbtrpo.report.verdicts`; the table one family,
    or the report's, :mod:`mbtrpo.report.family`)."""
    readings = readings_in(data)
    by_reading = [claims_under(under(data, reading)) for reading in readings]
    # The protocol reads the learners' evaluations only: the planners' claims do not move.
    applies = [
        [r.protocol == "deterministic" or c.artefact in LEARNER_ARTEFACTS for c in claims]
        for r, claims in zip(readings, by_reading, strict=True)
    ]
    by_reading = _judged_together(by_reading, applies)
    first = by_reading[0] if by_reading else []
    columns = {
        reading.name: [
            _cell(c) if applies[i][j] else NOT_APPLICABLE for j, c in enumerate(by_reading[i])
        ]
        for i, reading in enumerate(readings)
    }
    # Raw and adjusted p-values per cell, for readings.csv.
    details = {
        f"{reading.name} | {what}": [
            _detail(c, what) if applies[i][j] else "" for j, c in enumerate(by_reading[i])
        ]
        for i, reading in enumerate(readings)
        for what in DETAILS
    }
    table = pd.DataFrame(
        {
            "claim (paper)": [c.claim for c in first],
            "where": [c.artefact for c in first],
            "measured effect": [c.measure for c in first],
            **columns,
            **details,
        }
    )
    unjudged = table[list(columns)].isin(["no data", NOT_APPLICABLE])
    # A claim no reading can judge, and a reading that judges no claim (its runs have no
    # counterpart yet, say random shooting alone under a layout), are left out.
    kept = [name for name in columns if not unjudged[name].all()]
    rows = ~unjudged[kept].all(axis=1)
    kept_details = [f"{name} | {what}" for name in kept for what in DETAILS]
    return table.loc[
        rows, ["claim (paper)", "where", "measured effect", *kept, *kept_details]
    ].reset_index(drop=True)


DETAILS = ("n", "p", "p (Holm)", "p equivalence", "p equivalence (Holm)", "seeds needed")
"""The per-cell numbers readings.csv adds beside each reading's column (not in readings.md)."""


def _detail(claim: Claim, what: str) -> str:
    effect = claim.effect
    if effect is None:
        return ""
    values: dict[str, str | float] = {
        "n": f"{effect.counts[0]} vs {effect.counts[1]}",
        "p": effect.p_difference,
        "p (Holm)": effect.p_difference_adjusted,
        "p equivalence": effect.p_equivalence,
        "p equivalence (Holm)": effect.p_equivalence_adjusted,
        "seeds needed": effect.seeds_text(),
    }
    value = values[what]
    if isinstance(value, float):
        return f"{value:.3g}" if math.isfinite(value) else ""
    return value


def shown(table: pd.DataFrame) -> pd.DataFrame:
    """The readings table without the per-cell details (what readings.md shows)."""
    return table[[column for column in table.columns if " | " not in column]]


READINGS_NOTE = (
    "Each column judges the paper's claims on the runs made under one reading of a choice the "
    "paper leaves open (task options, re-planning, the evaluation protocol), every other choice "
    "at the project's default; "
    "a method without the switch (random shooting has no re-planning) takes part in every "
    "reading of it, and a column may combine switches (e.g. `reward timed, fresh re-planning`). "
    "Cells: effect (first named minus second, interquartile mean over seeds) [Yuen 95% "
    "confidence interval] and verdict by the report's rule (Yuen's test of interquartile "
    "means, equivalence within the claim's margin, Holm–Bonferroni over every test of the "
    "report as one family, so that a comparison shown here and in the checklist has one "
    "verdict; `readings.csv` has n, raw and adjusted p per cell): supported, opposite "
    "(either marked `(within ±m)` where the "
    "equivalence test too puts the difference inside the margin m: real, but too small to "
    "matter), equivalent, undecided (with the seeds per group "
    "80% power would need at the observed effect, at the report's Bonferroni level), too few "
    "seeds; then P(better), the chance that a run of the first named does better than one of "
    "the second (rliable's probability of improvement over all pairs of their runs, none for a "
    "time to a threshold). The `stochastic evaluation` "
    "column reads the learners' evaluation episodes with actions drawn from the policy instead "
    "of its mean action (– : a planner's claim, which the protocol does not touch)."
)


def write_readings(table: pd.DataFrame, out_dir: Path) -> None:
    """``readings.md`` (the verdicts) and ``readings.csv`` (with every cell's n and p-values)."""
    title = "# The paper's claims under each reading of its open choices"
    write_titled_table(out_dir, "readings", table, shown(table), title, READINGS_NOTE)
