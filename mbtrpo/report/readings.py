"""The paper's claims under every reading of its open choices: ``readings.md``.

A *reading* is one way of filling in what the paper leaves open (``shared/DESIGN.md`` §1a): the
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
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from mbtrpo.config import EffectiveActionConfig
from mbtrpo.report.claims import (
    NO_DATA,
    SUPPORTED,
    Claim,
    learner_claims,
    planner_claims,
    table1_claims,
)
from mbtrpo.report.document import markdown_table
from mbtrpo.report.learning import task_learners
from mbtrpo.report.load import ReportData
from mbtrpo.transfer_metrics import PROTOCOL_COLUMNS, Protocol
from mbtrpo.variants import options_in_words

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
    ids = set(kept["run_id"])
    return dataclasses.replace(
        data,
        runs=kept.reset_index(drop=True),
        curves=data.curves[data.curves["run_id"].isin(ids)].reset_index(drop=True),
        episodes=data.episodes[data.episodes["run_id"].isin(ids)].reset_index(drop=True),
        protocol=reading.protocol,
    )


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
    if claim.verdict == NO_DATA or claim.effect is None:
        return "no data"
    digits = 2 if abs(claim.effect.estimate) < 1 else 1
    if claim.verdict == SUPPORTED:
        verdict = "supported"
    elif claim.reason.startswith("our data show the opposite"):
        verdict = "opposite"
    else:
        verdict = "not supported"
    return f"{claim.effect.format(digits)} {verdict}"


def readings_table(data: ReportData) -> pd.DataFrame:
    """Rows: the paper's claims (with where and what is measured); columns: the readings;
    cells: ``effect [95% CI] verdict`` (``opposite``: the interval lies on the other side)."""
    readings = readings_in(data)
    columns: dict[str, list[str]] = {}
    first: list[Claim] = []
    for reading in readings:
        claims = claims_under(under(data, reading))
        first = first or claims
        # The protocol reads the learners' evaluations only: the planners' claims do not move.
        columns[reading.name] = [
            _cell(c) if reading.protocol == "deterministic" or c.artefact in LEARNER_ARTEFACTS
            else NOT_APPLICABLE
            for c in claims
        ]  # fmt: skip
    table = pd.DataFrame(
        {
            "claim (paper)": [c.claim for c in first],
            "where": [c.artefact for c in first],
            "measured effect": [c.measure for c in first],
            **columns,
        }
    )
    unjudged = table[list(columns)].isin(["no data", NOT_APPLICABLE])
    # A claim no reading can judge, and a reading that judges no claim (its runs have no
    # counterpart yet, say random shooting alone under a layout), are left out.
    kept = [name for name in columns if not unjudged[name].all()]
    rows = ~unjudged[kept].all(axis=1)
    return table.loc[rows, ["claim (paper)", "where", "measured effect", *kept]].reset_index(
        drop=True
    )


READINGS_NOTE = (
    "Each column judges the paper's claims on the runs made under one reading of a choice the "
    "paper leaves open, every other choice at the project's default (`shared/DESIGN.md` §1a); "
    "a method without the switch (random shooting has no re-planning) takes part in every "
    "reading of it. Cells: effect (first named minus second, mean over seeds) [95% bootstrap "
    "interval over seeds] and verdict — supported (the interval lies on the claimed side), "
    "not supported (it includes no difference, or too few seeds), opposite (it lies on the "
    "other side). The `stochastic evaluation` column reads the learners' evaluation episodes "
    "with actions drawn from the policy instead of its mean action (– : a planner's claim, which "
    "the protocol does not touch)."
)


def write_readings(table: pd.DataFrame, out_dir: Path) -> None:
    """``readings.md`` and ``readings.csv`` in ``out_dir``."""
    table.to_csv(out_dir / "readings.csv", index=False)
    text = "# The paper's claims under each reading of its open choices\n\n"
    text += READINGS_NOTE + "\n\n" + markdown_table(table) + "\n"
    (out_dir / "readings.md").write_text(text)
