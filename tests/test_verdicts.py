"""The verdict rule's error rates, checked by simulation through the report's own functions.

Each check draws many groups with a known truth and counts verdicts. The repetitions are seeded
(the test is deterministic); each tolerance is about 2.5 binomial standard errors of the rate
at that number of repetitions. A percentile bootstrap over 3 seeds calls identical groups
different about 19% of the time: it fails the first test by far.
"""

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.power import TTestIndPower

from mbtrpo.report.verdicts import (
    ALPHA,
    EQUIVALENT,
    OPPOSITE,
    SUPPORTED,
    TOO_FEW,
    TRIM,
    UNDECIDED,
    compare,
    decide,
    holm,
    seeds_for_power,
    verdict_of,
)
from mbtrpo.report.verdicts import _spread as _spread

DATA = Path(__file__).resolve().parents[1] / "data"


def test_holm_is_statsmodels_holm() -> None:
    rng = np.random.default_rng(5)
    for size in (1, 2, 7, 40):
        p = rng.uniform(0, 0.2, size)
        p[: size // 3] = p[0]  # ties
        np.testing.assert_allclose(holm(p), multipletests(p, alpha=ALPHA, method="holm")[1])


def _tolerance(rate: float, repetitions: int) -> float:
    return 2.5 * math.sqrt(rate * (1 - rate) / repetitions)


def _draw(rng: np.random.Generator, shape: str, n: int, shift: float = 0.0) -> np.ndarray:
    if shape == "normal":
        return rng.normal(shift, 1.0, n)
    return rng.lognormal(0.0, 1.0, n) + shift  # skewed: the same law in both groups


@pytest.mark.parametrize("shape", ["normal", "skewed"])
@pytest.mark.parametrize("n", [3, 5, 10])
def test_identical_groups_are_called_different_at_most_at_the_nominal_rate(
    shape: str, n: int
) -> None:
    rng = np.random.default_rng(1000 * n + len(shape))
    repetitions = 500
    different = 0
    for _ in range(repetitions):
        comparison = compare(_draw(rng, shape, n), _draw(rng, shape, n), True, margin=0.5)
        different += verdict_of(comparison) in (SUPPORTED, OPPOSITE)
    assert different / repetitions <= ALPHA + _tolerance(ALPHA, repetitions)


def test_a_family_of_identical_comparisons_errs_at_most_at_the_nominal_rate() -> None:
    # Holm–Bonferroni over a table: the chance of any false verdict in the family.
    rng = np.random.default_rng(7)
    repetitions, size = 200, 5
    families_with_an_error = 0
    for _ in range(repetitions):
        family = [
            compare(rng.normal(size=5), rng.normal(size=5), True, margin=0.1) for _ in range(size)
        ]
        verdicts = [verdict_of(c) for c in decide(family)]
        families_with_an_error += any(v in (SUPPORTED, OPPOSITE, EQUIVALENT) for v in verdicts)
    assert families_with_an_error / repetitions <= ALPHA + _tolerance(ALPHA, repetitions)


def test_the_power_estimate_matches_the_observed_rejection_rate() -> None:
    effect = 1.0  # in standard deviations
    assert seeds_for_power(effect, 1.0) == 17  # a two-sided t-test at 0.05: 17 per group
    # Yuen's test on interquartile means estimates its spread from the winsorized variance: on
    # normal groups about 1.09 standard deviations, so it needs a few more seeds.
    rng = np.random.default_rng(11)
    spread = _spread(rng.normal(size=200_000), TRIM)
    needed = seeds_for_power(effect, spread)
    predicted = float(TTestIndPower().power(effect_size=effect / spread, nobs1=needed, alpha=ALPHA))
    repetitions = 500
    supported = 0
    for _ in range(repetitions):
        comparison = compare(rng.normal(effect, 1, needed), rng.normal(0, 1, needed), True, 0.1)
        supported += verdict_of(comparison) == SUPPORTED
    assert abs(supported / repetitions - predicted) <= _tolerance(predicted, repetitions)
    # From data, the estimate uses the observed effect and spread, at the Bonferroni level of
    # its family (alone: its two tests).
    drawn = compare(rng.normal(effect, 1, 400), rng.normal(0, 1, 400), True, 0.1)
    assert drawn is not None and drawn.seeds_needed is not None
    assert abs(drawn.seeds_needed - seeds_for_power(effect, spread, ALPHA / 2)) <= 4
    (in_family, _) = decide([drawn, drawn])
    assert in_family is not None and in_family.family_tests == 4
    assert in_family.seeds_needed == seeds_for_power(
        abs(drawn.estimate), drawn.pooled_std, ALPHA / 4
    )


def _rare_dips(rng: np.random.Generator, n: int) -> np.ndarray:
    """Per-seed values as on Pothole: each seed the mean of its last 3 evaluations near 54.5,
    of which each is, with probability 2/60, a catastrophe of −19,450.5 (the shipped stores:
    2 of 60 late MB-TRPO evaluations below −1,000, one of −19,450.5)."""
    evaluations = rng.normal(54.5, 0.5, (n, 3))
    evaluations[rng.random((n, 3)) < 2 / 60] = -19_450.5
    return evaluations.mean(axis=1)


def _rate_against_a_tight_group_of_the_same_location(trim: float, sizes: tuple[int, int]) -> float:
    """How often a rare-dip group and a tight group whose centre is the dip group's own
    population ``trim``-trimmed mean (the estimand of the rule at ``trim``; 0: the mean) are
    called different: a false verdict every time."""
    rng = np.random.default_rng(31 + sizes[0])
    centre = float(scipy.stats.trim_mean(_rare_dips(rng, 400_000), trim))
    repetitions, different = 500, 0
    for _ in range(repetitions):
        first, second = _rare_dips(rng, sizes[0]), rng.normal(centre, 0.5, sizes[1])
        comparison = compare(first, second, True, margin=math.nan, trim=trim)
        different += verdict_of(comparison) in (SUPPORTED, OPPOSITE)
    return different / repetitions


@pytest.mark.parametrize("sizes", [(10, 10), (7, 10), (3, 10)])
def test_rare_catastrophes_do_not_make_false_verdicts(sizes: tuple[int, int]) -> None:
    rate = _rate_against_a_tight_group_of_the_same_location(TRIM, sizes)
    assert rate <= ALPHA + _tolerance(ALPHA, 500)


def test_plain_welch_fails_the_rare_catastrophes_case() -> None:
    # The self-test can fail: switched back to plain means (Welch's test), the same check finds
    # about a third of the comparisons called different, because most samples of ten hold no
    # dip and the mean is then far from the group's true mean.
    rate = _rate_against_a_tight_group_of_the_same_location(0.0, (10, 10))
    assert rate > 0.25


def _store_pools() -> dict[str, np.ndarray]:
    """Per-seed asymptotes (mean of the last 3 evaluations) of every learner method of the
    shipped Figure 8 and Figure 9 stores: the shapes the rule meets (dips, two modes)."""
    import pyarrow.dataset as ds

    pools = {}
    for store in ("fig8-10", "cheetah-fig9-10"):
        curves = ds.dataset(DATA / store / "curves", format="parquet", partitioning="hive")
        table = curves.to_table(filter=ds.field("stage") == "learner").to_pandas()
        for method, rows in table.groupby("method"):
            last = rows.sort_values("step").groupby("run_id")["eval_return_mean"]
            pools[f"{store}/{method}"] = last.apply(lambda r: r.tail(3).mean()).to_numpy(float)
    return pools


def test_groups_resampled_from_the_shipped_stores_err_at_most_at_the_nominal_rate() -> None:
    # Both groups drawn with replacement from one method's shipped per-seed values: the same
    # law, with its real dips and modes.
    rng = np.random.default_rng(37)
    repetitions = 300
    for name, pool in _store_pools().items():
        for sizes in ((10, 10), (3, 10)):
            different = sum(
                verdict_of(
                    compare(rng.choice(pool, sizes[0]), rng.choice(pool, sizes[1]), True, math.nan)
                )
                in (SUPPORTED, OPPOSITE)
                for _ in range(repetitions)
            )
            assert different / repetitions <= ALPHA + _tolerance(ALPHA, repetitions), name


def test_a_report_sized_family_errs_at_most_at_the_nominal_rate() -> None:
    # A readings-style table (11 claims x 8 readings, every cell a true null) decided as the
    # report decides: one family (mbtrpo.report.family), the table's cells registered, then
    # decided. Judged row by row instead (each row its own family), about 22% of such tables
    # held a false verdict.
    from mbtrpo.report.family import ReportFamily, judge

    rng = np.random.default_rng(41)
    repetitions = 120
    with_an_error = 0
    for _ in range(repetitions):
        cells = [
            compare(rng.normal(size=10), rng.normal(size=10), True, math.nan) for _ in range(88)
        ]
        family = ReportFamily()
        with family.collecting():
            for row in range(11):
                judge(cells[row * 8 : row * 8 + 8])
        family.close()
        with family.deciding():
            decided = [judge(cells[row * 8 : row * 8 + 8]) for row in range(11)]
        verdicts = [verdict_of(c) for row in decided for c in row]
        with_an_error += any(v in (SUPPORTED, OPPOSITE, EQUIVALENT) for v in verdicts)
    assert with_an_error / repetitions <= ALPHA + _tolerance(ALPHA, repetitions)


def test_equivalence_holds_for_identical_groups_and_never_for_twice_the_margin() -> None:
    rng = np.random.default_rng(13)
    margin = 0.5
    repetitions = 200
    verdicts = [
        verdict_of(compare(rng.normal(size=200), rng.normal(size=200), True, margin))
        for _ in range(repetitions)
    ]
    # All but the difference test's own false alarms (α): TOST's power is ~1 here.
    share = verdicts.count(EQUIVALENT) / repetitions
    assert share >= 1 - ALPHA - _tolerance(ALPHA, repetitions)
    for n in (3, 10, 100):
        apart = [
            verdict_of(compare(rng.normal(2 * margin, 1, n), rng.normal(0, 1, n), True, margin))
            for _ in range(150)
        ]
        assert EQUIVALENT not in apart


def test_the_other_side_is_opposite_and_small_groups_are_not_tested() -> None:
    rng = np.random.default_rng(17)
    worse = compare(rng.normal(-3, 1, 10), rng.normal(0, 1, 10), True, 0.5)
    assert verdict_of(worse) == OPPOSITE
    fewer = compare([1.0, 2.0], [0.0, 1.0, 2.0], True, 0.5)
    assert fewer is not None and verdict_of(fewer) == TOO_FEW and fewer.seeds_needed is None
    assert compare([], [1.0, 2.0, 3.0], True, 0.5) is None
    undecided = compare([1.0, 2.0, 3.0], [1.5, 2.5, 0.5], True, 0.5)
    assert verdict_of(undecided) == UNDECIDED
    assert undecided is not None and undecided.seeds_text().endswith("seeds")


def test_a_real_difference_inside_the_margin_says_it_is_too_small_to_matter() -> None:
    # Ten tight seeds a side detect a difference of 12 on a margin of ±250 (HalfCheetah's
    # jumpstart): the difference test rejects, and so does the equivalence test. The verdict
    # stays the difference's, and both the checklist and a readings cell say it is small.
    from mbtrpo.report.claim import judged, make_claim
    from mbtrpo.report.readings import _cell
    from mbtrpo.report.verdicts import Margin

    rng = np.random.default_rng(23)
    margin = Margin(250.0, "a tenth of the task's scale")
    small, large = (
        make_claim(
            "starts better",
            "Fig. 9",
            "first return",
            (rng.normal(difference, 5, 10), rng.normal(0, 1, 10)),
            True,
            margin,
        )
        for difference in (-12, -600)
    )
    small, large = judged([small, large])
    assert small.verdict == large.verdict == OPPOSITE
    assert small.within_margin and not large.within_margin
    assert small.reason.endswith("after Holm): too small to matter")
    assert "too small" not in large.reason
    assert _cell(small).endswith(" opposite (within ±250); P(better) 0.00")
    assert _cell(large).endswith(" opposite; P(better) 0.00")
    # The variants' tables say it as the readings table does.
    from mbtrpo.report.comparisons import _cell as variant_cell

    assert variant_cell(small, 1).endswith(" opposite (within ±250); P(better) 0.00")
    assert variant_cell(large, 1).endswith(" opposite; P(better) 0.00")


def test_a_censored_difference_is_never_said_to_be_within_the_margin() -> None:
    # Runs that never reached a threshold: the true effect is at least the measured one
    # (bound "lower"), so a small measured difference says nothing about the margin.
    from mbtrpo.report.claim import judged, make_claim
    from mbtrpo.report.verdicts import Margin

    rng = np.random.default_rng(29)
    values = (rng.normal(12, 1, 10), rng.normal(0, 1, 10))
    margin = Margin(10_000.0, "samples")
    exact, censored = judged(
        [
            make_claim("sooner", "Fig. 9", "samples", values, True, margin),
            make_claim("sooner", "Fig. 9", "samples", values, True, margin, bound="lower"),
        ]
    )
    assert exact.verdict == censored.verdict == SUPPORTED
    assert exact.within_margin and not censored.within_margin
    assert "too small" not in censored.reason


def test_the_margins_listed_are_the_measured_claims_with_their_task_named() -> None:
    # A store of HalfCheetah runs only: Pothole's claims have no runs (no effect) and test
    # nothing against their margins, so the report's "Margins:" names HalfCheetah's alone.
    from mbtrpo.report.claim import make_claim, margin_for, margins_used

    rng = np.random.default_rng(31)
    measured = (rng.normal(0, 1, 5), rng.normal(0, 1, 5))
    none = (np.array([]), np.array([]))
    claims = [
        make_claim(
            f"starts better ({task})",
            "Fig. 9",
            "first evaluation return, A − B",
            v,
            True,
            margin_for("return", task),
        )
        for task, v in (("halfcheetah", measured), ("pothole", none), ("halfcheetah", measured))
    ]
    assert claims[1].effect is None
    assert margins_used(claims) == [
        "first evaluation return: ±250 (halfcheetah: 5% of the ~5,000 the best runs here reach)"
    ]
    assert math.isnan(margin_for("return", "my-task").value)
