"""The paper's claims as a checklist, each with the effect we measure and its 95% interval.

An effect is a difference between two methods' means over seeds (the first named minus the
second), with a stratified bootstrap interval over seeds. A claim is **supported** when the whole
interval lies on the side the paper claims; otherwise it is **not supported by our data** (the
interval includes no difference, lies on the other side, or one seed gives no interval); with no
runs for one side it is **no data**. Times to a threshold count a run that never reached it as
its last sample count, a bound on its true time: a verdict is drawn only where that bound cannot
overturn it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from mbtrpo.method_table import EFF_PLANNER, MBMF, MBTRPO, RS_PLANNER, TRPO
from mbtrpo.report.learning import RunMeasures
from mbtrpo.report.load import ReportData, select
from mbtrpo.report.series import learner_reward_per_epoch, teacher_metric
from mbtrpo.report.stats import Interval, difference_of_means, interval, interval_over_runs
from mbtrpo.report.table1 import goal_lengths

Bound = Literal["exact", "upper", "lower", "open"]

SUPPORTED = "supported"
NOT_SUPPORTED = "not supported by our data"
NO_DATA = "no data"


@dataclass(frozen=True)
class Claim:
    claim: str
    artefact: str
    measure: str
    """What is measured: ``A − B`` of a per-run quantity, with its unit."""
    effect: Interval | None
    higher_is_claimed: bool
    """Whether the paper claims a positive effect (else a negative one)."""
    note: str = ""
    bound: Bound = "exact"
    """How the measured effect relates to the true one when runs are censored (a threshold never
    reached counts as the run's last sample count): ``upper``: the true effect is at most the
    measured one; ``lower``: at least; ``open``: either."""

    def _side(self, positive: bool) -> bool:
        """Whether the interval lies wholly on the ``positive`` side, censoring notwithstanding."""
        assert self.effect is not None
        on_side = self.effect.excludes(0.0) and (self.effect.estimate > 0) == positive
        kept = self.bound == "exact" or self.bound == ("lower" if positive else "upper")
        return on_side and kept

    @property
    def verdict(self) -> str:
        if self.effect is None or not math.isfinite(self.effect.estimate):
            return NO_DATA
        return SUPPORTED if self._side(self.higher_is_claimed) else NOT_SUPPORTED

    @property
    def reason(self) -> str:
        if self.verdict == NO_DATA:
            return self.note or "one side has no finished runs"
        effect = self.effect
        assert effect is not None
        if self.verdict == SUPPORTED:
            why = "the interval lies on the claimed side"
        elif not effect.has_interval:
            why = "too few seeds for an interval"
        elif self._side(not self.higher_is_claimed):
            why = "our data show the opposite"
        elif effect.excludes(0.0):
            why = "runs that never reached the threshold leave it open"
        else:
            why = "the interval includes no difference"
        return f"{why}; {self.note}" if self.note else why


def bound_of(target_censored: bool, baseline_censored: bool) -> Bound:
    """How a difference of times (target − baseline) with censored runs bounds the true one."""
    if target_censored and baseline_censored:
        return "open"
    if baseline_censored:
        return "upper"  # the baseline's true times are longer: the true difference is smaller
    return "lower" if target_censored else "exact"


def _difference(a: np.ndarray, b: np.ndarray) -> Interval | None:
    if len(a) == 0 or len(b) == 0:
        return None
    return interval([a, b], difference_of_means)


def _per_run(table: pd.DataFrame) -> np.ndarray:
    """The mean over epochs (rows) of each run (column)."""
    if table.empty:
        return np.array([])
    return table.mean(axis=0).to_numpy(float)


def _epoch_one(table: pd.DataFrame) -> np.ndarray:
    return table.loc[1].to_numpy(float) if 1 in table.index else np.array([])


def table1_claims(data: ReportData) -> list[Claim]:
    """Table I and Fig 7 on Pothole: goals, steps to goal, collisions."""
    eff = select(data, "pothole", EFF_PLANNER.name, "eff")
    rs = select(data, "pothole", RS_PLANNER.name, "rs")
    eff_lengths, rs_lengths = goal_lengths(data, eff), goal_lengths(data, rs)
    goals = _difference(
        np.array([len(x) for x in eff_lengths], float),
        np.array([len(x) for x in rs_lengths], float),
    )

    def pooled_mean_difference(a: list[np.ndarray], b: list[np.ndarray]) -> float:
        joined_a, joined_b = np.concatenate(a), np.concatenate(b)
        if len(joined_a) == 0 or len(joined_b) == 0:
            return math.nan
        return float(joined_a.mean() - joined_b.mean())

    steps = (
        interval_over_runs([eff_lengths, rs_lengths], pooled_mean_difference)
        if eff_lengths and rs_lengths
        else None
    )
    collisions = _difference(
        _per_run(teacher_metric(data, eff, "collisions")),
        _per_run(teacher_metric(data, rs, "collisions")),
    )
    return [
        Claim(
            "The effective-action planner reaches the goal more often",
            "Table I",
            "goals per run, eff − rs",
            goals,
            True,
        ),
        Claim(
            "The effective-action planner reaches the goal in fewer steps",
            "Table I",
            "steps to goal (pooled over goal episodes), eff − rs",
            steps,
            False,
        ),
        Claim(
            "The effective-action planner collides less",
            "Fig. 7",
            "collision steps per epoch (mean over epochs), eff − rs",
            collisions,
            False,
        ),
    ]


def planner_claims(data: ReportData, task: str, artefact: str) -> list[Claim]:
    """Figs 4–5: the effective-action planner starts better and learns faster (rs and TRPO)."""
    eff = select(data, task, EFF_PLANNER.name, "eff")
    rs = select(data, task, RS_PLANNER.name, "rs")
    trpo = select(data, task, TRPO.name, "TRPO")
    eff_reward = teacher_metric(data, eff, "reward")
    rs_reward = teacher_metric(data, rs, "reward")
    epochs = int(eff_reward.index.max()) if not eff_reward.empty else 0
    trpo_reward = learner_reward_per_epoch(data, trpo)
    trpo_note = ""
    if not trpo_reward.empty:
        trpo_reward = trpo_reward[trpo_reward.index <= epochs]
        if len(trpo_reward) < epochs:
            trpo_note = f"TRPO covers {len(trpo_reward)} of the planner's {epochs} epochs"
    where = f"({task})"
    return [
        Claim(
            f"Our planner starts better than random shooting {where}",
            artefact,
            "reward in epoch 1, eff − rs",
            _difference(_epoch_one(eff_reward), _epoch_one(rs_reward)),
            True,
        ),
        Claim(
            f"Our planner starts better than TRPO {where}",
            artefact,
            "reward in epoch 1 (TRPO: its first 512 samples), eff − TRPO",
            _difference(_epoch_one(eff_reward), _epoch_one(trpo_reward)),
            True,
        ),
        Claim(
            f"Our planner learns faster than random shooting {where}",
            artefact,
            "mean reward per epoch over all epochs (area under the curve / epochs), eff − rs",
            _difference(_per_run(eff_reward), _per_run(rs_reward)),
            True,
        ),
        Claim(
            f"Our planner learns faster than TRPO {where}",
            artefact,
            "mean reward per epoch over the planner's epochs, eff − TRPO",
            _difference(_per_run(eff_reward), _per_run(trpo_reward)),
            True,
            trpo_note,
        ),
    ]


def aggregation_claims(data: ReportData) -> list[Claim]:
    """Fig 6: aggregation beats fine-tuning on D_RL alone."""
    with_agg = select(data, "pothole", EFF_PLANNER.name, "with")
    without = select(data, "pothole", EFF_PLANNER.name, "without", aggregation=False)
    effect = _difference(
        _per_run(teacher_metric(data, with_agg, "reward")),
        _per_run(teacher_metric(data, without, "reward")),
    )
    return [
        Claim(
            "Aggregation (D_rand ∪ D_RL) beats fine-tuning on D_RL alone",
            "Fig. 6",
            "mean reward per epoch, with − without aggregation",
            effect,
            True,
        ),
    ]


def _pair_claims(
    target: RunMeasures | None,
    baseline: RunMeasures | None,
    name: str,
    where: str,
    threshold: float,
) -> list[tuple[str, str, Interval | None, bool, str, Bound]]:
    """(claim, measure, effect, higher is claimed, note, bound) of MB-TRPO against ``name``."""
    start = final = time = equal = None
    note: str = ""
    equal_note: str = ""
    bound: Bound = "exact"
    if target is not None and baseline is not None:
        start = _difference(target.start, baseline.start)
        final = _difference(target.final, baseline.final)
        equal, equal_note = _at_equal_samples(target, baseline)
        reached = (int(target.reached.sum()), int(baseline.reached.sum()))
        note = (
            f"threshold {threshold:g}; reached by {reached[0]}/{len(target.reached)} MB-TRPO "
            f"and {reached[1]}/{len(baseline.reached)} {name} runs (a run that never reached it "
            "counts its last sample count)"
        )
        if sum(reached) > 0:
            time = _difference(target.time_to_threshold, baseline.time_to_threshold)
            bound = bound_of(not target.reached.all(), not baseline.reached.all())
    return [
        (f"MB-TRPO has a jumpstart over {name} {where}",
         f"first evaluation return, MB-TRPO − {name}", start, True, "", "exact"),
        (f"MB-TRPO reaches the threshold sooner than {name} {where}",
         f"real samples (teacher's included) to the threshold, MB-TRPO − {name}",
         time, False, note, bound),
        (f"MB-TRPO has better asymptotic performance than {name} {where}",
         f"mean of the last 3 evaluation returns, MB-TRPO − {name}", final, True, "", "exact"),
        (f"MB-TRPO has better asymptotic performance than {name}, at equal real samples {where}",
         f"evaluation return at the real-sample count both reach, MB-TRPO − {name}",
         equal, True, equal_note, "exact"),
    ]  # fmt: skip


def _at_equal_samples(target: RunMeasures, baseline: RunMeasures) -> tuple[Interval | None, str]:
    """Both methods' returns at the largest real-sample count (teacher's included) that every
    run of both reaches: the last 3 evaluations of a run that also counts a teacher's samples
    lie further along the axis than a baseline of as many learner steps."""
    curves = [*target.curves.values(), *baseline.curves.values()]
    if not curves:
        return None, ""
    samples = min(float(curve.real_samples[-1]) for curve in curves)
    values = [
        np.array([curve.return_at(samples) for curve in m.curves.values()], dtype=float)
        for m in (target, baseline)
    ]
    kept = [v[np.isfinite(v)] for v in values]  # a run that starts after it has no value
    if not len(kept[0]) or not len(kept[1]):
        late = "MB-TRPO" if not len(kept[0]) else "baseline"
        return None, f"no {late} evaluation by {samples:,.0f} real samples, where a run ends"
    note = f"at {samples:,.0f} real samples (the last evaluation at or before it)"
    return _difference(kept[0], kept[1]), note


def learner_claims(
    measures: Mapping[str, RunMeasures], task: str, artefact: str, threshold: float
) -> list[Claim]:
    """Figs 8–9: MB-TRPO beats TRPO and MB-MF in jumpstart, time to threshold, asymptote."""
    present = {k: m for k, m in measures.items() if len(m.final)}
    claims = []
    for key, name in ((TRPO.name, "TRPO"), (MBMF.name, "MB-MF")):
        rows = _pair_claims(
            present.get(MBTRPO.name), present.get(key), name, f"({task})", threshold
        )
        for claim, measure, effect, higher, note, bound in rows:
            claims.append(Claim(claim, artefact, measure, effect, higher, note, bound))
    return claims


def claims_table(claims: list[Claim]) -> pd.DataFrame:
    """The checklist as a table of strings."""
    return pd.DataFrame(
        [
            {
                "claim (paper)": c.claim,
                "where": c.artefact,
                "measured effect": c.measure,
                "effect [95% CI]": c.effect.format(2 if _small(c.effect) else 1)
                if c.effect is not None
                else "–",
                "verdict": c.verdict,
                "why": c.reason,
            }
            for c in claims
        ]
    )


def _small(effect: Interval) -> bool:
    return math.isfinite(effect.estimate) and abs(effect.estimate) < 1
