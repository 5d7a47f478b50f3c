"""A claim of the paper, the effect that tests it, its margin and verdict, and the checklist table.

An effect is a difference between two methods' interquartile means over seeds (the first named
minus the second); the verdict is :mod:`mbtrpo.report.verdicts`' rule (Yuen's test of trimmed
means for a difference, two one-sided tests for equivalence within the claim's margin,
Holm–Bonferroni over every test of the report: :mod:`mbtrpo.report.family`). The paper's claims
themselves are :mod:`mbtrpo.report.claims`'.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from mbtrpo.report.family import judge
from mbtrpo.report.stats import interval, probability_of_improvement
from mbtrpo.report.verdicts import (
    ALPHA,
    EQUIVALENT,
    NO_DATA,
    OPPOSITE,
    SUPPORTED,
    TOO_FEW,
    UNDECIDED,
    Comparison,
    Margin,
    compare,
    verdict_of,
)

Bound = Literal["exact", "upper", "lower", "open"]

__all__ = ["EQUIVALENT", "NO_DATA", "OPPOSITE", "SUPPORTED", "TOO_FEW", "UNDECIDED"]

MARGINS: dict[tuple[str, str], Margin] = {
    ("goals", "pothole"): Margin(
        5.0, "a twentieth of the ~100 goals per run either planner reaches"
    ),
    ("steps", "pothole"): Margin(5.0, "under 5% of the ~120–140 steps a goal takes"),
    ("collisions", "pothole"): Margin(
        0.25, "a quarter of a collision step per 512-step epoch: one contact in four epochs"
    ),
    ("reward", "pothole"): Margin(10.0, "4% of a late epoch's reward (about 250)"),
    ("reward", "halfcheetah"): Margin(10.0, "5% of a typical epoch's reward (about 200)"),
    ("return", "pothole"): Margin(5.0, "a tenth of a collision-free path's return (54.6)"),
    ("return", "halfcheetah"): Margin(250.0, "5% of the ~5,000 the best runs here reach"),
    ("samples", "pothole"): Margin(
        5_120.0, "half the evaluation interval (10,240): times are read off that grid"
    ),
    ("samples", "halfcheetah"): Margin(
        10_000.0, "half the evaluation interval (20,000): times are read off that grid"
    ),
}
"""Equivalence margins: the largest difference that does not matter, per measured quantity and
task, each with its reason (printed in the report)."""
NO_MARGIN = Margin(math.nan, "no margin stated for this task: equivalence is not tested")


def margin_for(quantity: str, task: str) -> Margin:
    """The equivalence margin of ``quantity`` (goals, steps, collisions, reward, return,
    samples) on ``task``, its reason naming the task; a task without one gets NaN (never
    ``equivalent``)."""
    margin = MARGINS.get((quantity, task))
    return NO_MARGIN if margin is None else Margin(margin.value, f"{task}: {margin.reason}")


@dataclass(frozen=True)
class Claim:
    claim: str
    artefact: str
    measure: str
    """What is measured: ``A − B`` of a per-run quantity, with its unit."""
    effect: Comparison | None
    higher_is_claimed: bool
    """Whether the paper claims a positive effect (else a negative one)."""
    margin: Margin = NO_MARGIN
    note: str = ""
    bound: Bound = "exact"
    """How the measured effect relates to the true one when runs are censored (a threshold never
    reached counts as the run's last sample count): ``upper``: the true effect is at most the
    measured one; ``lower``: at least; ``open``: either."""

    def _kept(self, positive: bool) -> bool:
        """Whether censoring leaves a conclusion on the ``positive`` side standing."""
        return self.bound == "exact" or self.bound == ("lower" if positive else "upper")

    @property
    def verdict(self) -> str:
        verdict = verdict_of(self.effect)
        if verdict in (SUPPORTED, OPPOSITE):
            positive = (verdict == SUPPORTED) == self.higher_is_claimed
            return verdict if self._kept(positive) else UNDECIDED
        if verdict == EQUIVALENT and self.bound != "exact":
            return UNDECIDED
        return verdict

    @property
    def within_margin(self) -> bool:
        """Whether a ``supported`` or ``opposite`` difference is also inside the margin by the
        equivalence test: real, but smaller than what matters for the claim (many seeds detect
        a difference of any size). Only for exact measures: with censored runs the true effect
        may lie beyond the measured one, so nothing says it is small (as for ``equivalent``)."""
        effect = self.effect
        return (
            self.bound == "exact"
            and self.verdict in (SUPPORTED, OPPOSITE)
            and effect is not None
            and effect.p_equivalence_adjusted < ALPHA
        )

    @property
    def censored(self) -> bool:
        """Whether censored runs turned a rejection into ``undecided``."""
        return self.verdict == UNDECIDED and verdict_of(self.effect) != UNDECIDED

    @property
    def reason(self) -> str:
        verdict, effect = self.verdict, self.effect
        if verdict == NO_DATA:
            return self.note or "one side has no finished runs"
        assert effect is not None
        if verdict == TOO_FEW:
            why = f"fewer than 3 seeds in a group ({effect.counts[0]} and {effect.counts[1]})"
        elif verdict in (SUPPORTED, OPPOSITE):
            side = "claimed" if verdict == SUPPORTED else "other"
            why = (
                f"{effect.test} p = {effect.p_difference_adjusted:.2g} after Holm "
                f"(raw {effect.p_difference:.2g}), effect on the {side} side"
            )
            if self.within_margin:
                why += (
                    f", but within ±{self.margin.value:g} (TOST p = "
                    f"{effect.p_equivalence_adjusted:.2g} after Holm): too small to matter"
                )
        elif verdict == EQUIVALENT:
            why = (
                f"equivalence (TOST) p = {effect.p_equivalence_adjusted:.2g} after Holm: no "
                f"effect as large as ±{self.margin.value:g}"
            )
        elif self.censored:
            why = "runs that never reached the threshold leave it open"
        else:
            equivalence = (
                f", TOST p = {effect.p_equivalence_adjusted:.2g}"
                if math.isfinite(effect.p_equivalence_adjusted)
                else ""
            )
            power = (
                f"{effect.seeds_text()} per group for 80% power at this effect"
                if effect.seeds_text()
                else "no power estimate for this test"
            )
            why = (
                f"no test rejects ({effect.test} p = {effect.p_difference_adjusted:.2g}"
                f"{equivalence} after Holm); {power}"
            )
        return f"{why}; {self.note}" if self.note else why


def judged(claims: Sequence[Claim]) -> list[Claim]:
    """``claims`` as one family: their tests adjusted together (Holm–Bonferroni)."""
    decided = judge([claim.effect for claim in claims])
    return [
        dataclasses.replace(claim, effect=effect)
        for claim, effect in zip(claims, decided, strict=True)
    ]


def bound_of(target_censored: bool, baseline_censored: bool) -> Bound:
    """How a difference of times (target − baseline) with censored runs bounds the true one."""
    if target_censored and baseline_censored:
        return "open"
    if baseline_censored:
        return "upper"  # the baseline's true times are longer: the true difference is smaller
    return "lower" if target_censored else "exact"


def make_claim(
    claim: str,
    artefact: str,
    measure: str,
    values: tuple[np.ndarray, np.ndarray],
    higher_is_claimed: bool,
    margin: Margin,
    note: str = "",
    bound: Bound = "exact",
) -> Claim:
    """A claim on the per-seed ``values`` (first, second), tested as the verdict rule says."""
    effect = compare(values[0], values[1], higher_is_claimed, margin.value)
    return Claim(claim, artefact, measure, effect, higher_is_claimed, margin, note, bound)


def _p(value: float) -> str:
    return f"{value:.2g}" if math.isfinite(value) else "–"


def claims_table(claims: list[Claim]) -> pd.DataFrame:
    """The checklist as a table of strings (the claims as judged: :func:`judged`)."""
    rows = []
    for c in claims:
        e = c.effect
        rows.append(
            {
                "claim (paper)": c.claim,
                "where": c.artefact,
                "measured effect": c.measure,
                "effect [95% CI]": e.format(2 if _small(e) else 1) if e is not None else "–",
                "difference of means": _mean_difference(e),
                "P(first > second) [95% CI]": _improvement(e),
                "n": f"{e.counts[0]} vs {e.counts[1]}" if e is not None else "–",
                "p": _p(e.p_difference) if e is not None else "–",
                "p (Holm)": _p(e.p_difference_adjusted) if e is not None else "–",
                "margin": f"±{c.margin.value:g}" if math.isfinite(c.margin.value) else "–",
                "p equivalence": _p(e.p_equivalence) if e is not None else "–",
                "p equivalence (Holm)": _p(e.p_equivalence_adjusted) if e is not None else "–",
                "verdict": c.verdict,
                "seeds needed (80% power)": e.seeds_text()
                if e is not None and c.verdict == UNDECIDED
                else "",
                "why": c.reason,
            }
        )
    return pd.DataFrame(rows)


def _mean_difference(effect: Comparison | None) -> str:
    """The plain means' difference beside the interquartile means' (``–`` for a time: its
    censored runs make a mean meaningless)."""
    if effect is None or effect.groups is None or effect.test != "Yuen":
        return "–"
    first, second = effect.groups
    difference = float(first.mean() - second.mean())
    return f"{difference:.{2 if abs(difference) < 1 else 1}f}"


def _improvement(effect: Comparison | None) -> str:
    """rliable's probability of improvement P(first > second) with its 95% stratified
    bootstrap interval (``–`` for a time, or a group of one run)."""
    if effect is None or effect.groups is None or effect.test != "Yuen":
        return "–"
    first, second = effect.groups
    return interval([first, second], probability_of_improvement).format(2)


def verdict_text(claim: Claim) -> str:
    """The verdict as a table's cell says it: ``undecided (14 seeds needed)`` with the seeds 80%
    power would need (not where censored runs made it undecided: no power estimate holds for
    those), ``supported (within ±250)`` or ``opposite (within ±250)`` where the difference is
    also inside the margin (:attr:`Claim.within_margin`)."""
    verdict = claim.verdict
    seeds = claim.effect.seeds_text() if claim.effect is not None else ""
    if verdict == UNDECIDED and not claim.censored and seeds:
        verdict = f"{UNDECIDED} ({seeds} needed)"
    if claim.within_margin:
        verdict = f"{verdict} (within ±{claim.margin.value:g})"
    return verdict


def improvement_text(claim: Claim) -> str:
    """``; P(better) p``: the chance that a run of the first group beats one of the second
    (rliable's probability of improvement, over all pairs of their runs; a half for a tie), in
    the claim's better direction. Read beside the IQM where a group is bimodal (learners that
    end upright or on their backs): the IQM of such a group says little of one run. Empty for
    a time to a threshold, whose censored runs have no order, and where nothing was measured."""
    effect = claim.effect
    if effect is None or effect.groups is None or claim.censored or effect.test != "Yuen":
        return ""
    first, second = effect.groups
    if not claim.higher_is_claimed:
        first, second = second, first
    return f"; P(better) {float(probability_of_improvement(first, second)):.2f}"


def _small(effect: Comparison) -> bool:
    return math.isfinite(effect.estimate) and abs(effect.estimate) < 1


def margins_used(claims: Sequence[Claim]) -> list[str]:
    """``quantity: ±value (task: reason)`` for each distinct margin of the measured
    ``claims`` (a claim without runs tests nothing against its margin)."""
    seen: dict[str, None] = {}  # a dict keeps the claims' order
    for claim in claims:
        margin = claim.margin
        if claim.effect is not None and math.isfinite(margin.value):
            quantity = claim.measure.split(",")[0]
            seen[f"{quantity}: ±{margin.value:g} ({margin.reason})"] = None
    return list(seen)
