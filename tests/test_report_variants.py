"""The report's "Every variant against a baseline" for learners: the claims of Figures 8 and 9
(jumpstart, time to threshold, asymptote) per variant, on a small real store made by the command
line (tiny runs of MB-TRPO and TRPO, 3 seeds each)."""

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mbtrpo.cli import main
from mbtrpo.report.comparisons import (
    ASYMPTOTE,
    ASYMPTOTE_MEAN,
    JUMPSTART,
    TaskComparison,
    _learner_tables,
    compare_variants,
    comparison_blocks,
    own_time_measure,
    time_measure,
    variants_of,
)
from mbtrpo.report.document import Table
from mbtrpo.report.load import ReportData, load
from tests.conftest import TINY_CLI_FLAGS
from tests.test_report_inheritance import LAYOUT

SEEDS = (0, 1, 2)
MBTRPO, TRPO = "mbtrpo (custom layout)", "trpo (custom layout)"
REACHED_BY_ALL = -1e9
"""A threshold every first evaluation reaches: each run's time is its first evaluation's real
samples, 0 for TRPO and the teacher's samples for MB-TRPO."""


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("variants")
    layout = root / "layout.yaml"  # the teacher finishes episodes: the clone's section has them
    layout.write_text(LAYOUT)
    out = root / "r"
    for method in ("mbtrpo", "trpo"):
        for seed in SEEDS:
            argv = ["run", "--task", "pothole", "--method", method, "--seed", str(seed)]
            argv += ["--epochs", "2", "--out", str(out), "--quiet", *TINY_CLI_FLAGS]
            argv += ["--config", str(layout), "--set", "teacher.steps_per_epoch=150"]
            assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def data(store: Path) -> ReportData:
    return load(store)


def _learners(
    data: ReportData, out: Path, baseline: str | None, threshold: float | None = None
) -> TaskComparison:
    given = {} if threshold is None else {"pothole": threshold}
    found = compare_variants(data, out, baseline, given)
    (learners,) = [c for c in found if c.kind == "learners"]
    return learners


def _first_evaluations(store: Path) -> pd.Series:
    """Per method: the mean over its runs of the stored step-0 evaluation return."""
    curves = pd.read_parquet(store / "curves")
    first = curves[(curves["stage"] == "learner") & (curves["step"] == 0)]
    runs = pd.read_parquet(store / "runs").set_index("run_id")["method"].astype(str)
    return first.groupby(first["run_id"].map(runs))["eval_return_mean"].mean()


def test_the_report_shows_figure_8s_measures_per_variant(store: Path) -> None:
    out = store.parent / "report"
    assert main(["report", str(store), "--out", str(out), "--baseline", TRPO]) == 0
    section = (out / "report.md").read_text().split("## Every variant against a baseline")[1]
    section = section.split("\n## ")[0]
    columns = (JUMPSTART, time_measure(50), own_time_measure(50), ASYMPTOTE, ASYMPTOTE_MEAN)
    for column in columns:
        assert f"| {column} | {column}, − {TRPO} |" in section
    assert f"| final evaluation return | final evaluation return, − {TRPO} |" in section
    # Tiny runs never reach Pothole's 50: no time is compared, and the cells say why.
    assert "(0/3 reached; the others count their last sample count)" in section
    assert "no data (no run of either reached it)" in section


def test_the_jumpstart_is_the_difference_of_the_first_evaluations(
    store: Path, data: ReportData, tmp_path: Path
) -> None:
    learners = _learners(data, tmp_path, TRPO)
    assert learners.baseline == TRPO and learners.threshold == 50.0
    figure8, others = learners.tables
    jumpstart = figure8.judged[MBTRPO, JUMPSTART]
    first = _first_evaluations(store)
    assert jumpstart.effect is not None and jumpstart.effect.counts == (3, 3)
    assert jumpstart.effect.estimate == pytest.approx(first["mbtrpo"] - first["trpo"])
    row = figure8.frame.set_index("variant").loc[MBTRPO]
    assert row[f"{JUMPSTART}, − {TRPO}"].startswith(f"{first['mbtrpo'] - first['trpo']:.1f}")
    # P(better): the share of (MB-TRPO run, TRPO run) pairs whose jumpstart MB-TRPO wins.
    ours, theirs = jumpstart.effect.groups or (np.array([]), np.array([]))
    wins = np.mean([float(a > b) + 0.5 * float(a == b) for a in ours for b in theirs])
    assert len(ours) == len(theirs) == 3
    assert row[f"{JUMPSTART}, − {TRPO}"].endswith(f"; P(better) {wins:.2f}")
    assert "final evaluation return" in others.frame.columns
    assert "final evaluation return" not in figure8.frame.columns
    # Two tables under one heading, each its own family.
    blocks = comparison_blocks([learners])
    assert [b.frame.columns[2] for b in blocks if isinstance(b, Table)][:2] == [
        JUMPSTART,
        "final evaluation return",
    ]
    # The family: the jumpstart's and the asymptote's difference and equivalence tests (the
    # checklist's margin for Pothole's return, ±5; no run reached 50: no time tested), not the
    # other table's (judged alone, outside a report's family).
    assert jumpstart.margin.value == 5.0
    assert jumpstart.effect.family_tests == 4


def test_fewer_samples_to_the_threshold_is_better(data: ReportData, tmp_path: Path) -> None:
    # Every run reaches the threshold at its first evaluation: TRPO at 0 real samples, MB-TRPO
    # after its teacher's. TRPO is the sooner on every seed; the log-rank test says so on the
    # claimed side (3 against 3 cannot go below p = 0.025, which the table's family does not
    # pass), and on the learner's own steps both start at 0: no difference.
    name, own = time_measure(REACHED_BY_ALL), own_time_measure(REACHED_BY_ALL)
    against_mbtrpo = _learners(data, tmp_path, MBTRPO, REACHED_BY_ALL)
    sooner = against_mbtrpo.tables[0].judged[TRPO, name]
    assert sooner.effect is not None and sooner.effect.estimate < 0
    assert sooner.effect.test == "log-rank" and not sooner.higher_is_claimed
    assert sooner.effect.p_claimed < 0.02 < 0.98 < sooner.effect.p_opposite
    assert sooner.verdict == "undecided"
    row = against_mbtrpo.tables[0].frame.set_index("variant").loc[TRPO]
    assert row[f"{name}, − {MBTRPO}"].endswith(" undecided")
    assert row[name] == "0 ± 0 (3/3 reached)"
    later = _learners(data, tmp_path, TRPO, REACHED_BY_ALL).tables[0].judged[MBTRPO, name]
    assert later.effect is not None and later.effect.estimate > 0
    assert later.effect.p_opposite < 0.02
    same = against_mbtrpo.tables[0].judged[TRPO, own]
    assert same.effect is not None and same.effect.estimate == 0 and same.verdict == "undecided"


def test_a_task_without_a_threshold_has_no_time_column(data: ReportData) -> None:
    learners = {k: s for k, s in variants_of(data, "pothole").items() if k in (MBTRPO, TRPO)}
    figure8, _ = _learner_tables(data, "pothole", learners, TRPO, math.nan)
    assert not [c for c in figure8.frame.columns if c.startswith("real samples to")]
    assert JUMPSTART in figure8.frame.columns
    assert "no time to threshold" in figure8.caption
