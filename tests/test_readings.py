"""The claims under each reading of the paper's open choices (readings.md), on synthetic runs
written through the real store: each reading is judged on its own runs."""

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from mbtrpo.report import build_report
from mbtrpo.report.load import load
from mbtrpo.report.readings import Reading, readings_in, readings_table, under
from mbtrpo.results.store import ResultStore
from tests.test_report import _learner, _run_row, _teacher

OFFSET = {"task_options.layout": "offset"}
FRESH = {"effective_action.replanning": "fresh"}


def _with_stochastic(curves: list[dict[str, Any]], shift: float) -> list[dict[str, Any]]:
    return [
        {**row, "eval_stochastic_return_mean": row["eval_return_mean"] + shift} for row in curves
    ]


def _dataset(root: Path) -> Path:
    store = ResultStore.open(root)
    for seed in range(3):
        # Default reading: eff reaches the goal more often (5 against 3 goals per run).
        store.write_run(_run_row("eff-planner", seed), *_teacher("eff-planner", seed, 200.0, 1))
        store.write_run(_run_row("rs-planner", seed), *_teacher("rs-planner", seed, 100.0, 1))
        # Fresh re-planning: eff as in the default; compared with the same rs runs.
        store.write_run(
            _run_row("eff-planner", seed, **FRESH), *_teacher("eff-planner", seed, 210.0, 1)
        )
        # Offset layout: the other way round (eff 3 goals, rs 5).
        store.write_run(
            _run_row("eff-planner", seed, **OFFSET), *_teacher("rs-planner", seed, 100.0, 1)
        )
        store.write_run(
            _run_row("rs-planner", seed, **OFFSET), *_teacher("eff-planner", seed, 200.0, 1)
        )
        # Learners: MB-TRPO starts above TRPO deterministically, below it stochastically.
        curves, episodes = _learner("trpo", seed, [0.0, 10.0, 20.0, 30.0])
        store.write_run(_run_row("trpo", seed), _with_stochastic(curves, 0.0), episodes)
        curves, episodes = _learner("mbtrpo", seed, [40.0, 52.0, 55.0, 56.0])
        store.write_run(_run_row("mbtrpo", seed), _with_stochastic(curves, -100.0), episodes)
    return root


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _dataset(tmp_path_factory.mktemp("readings") / "r")


def test_every_reading_in_the_runs_is_found(results: Path) -> None:
    names = [reading.name for reading in readings_in(load(results))]
    assert names[0] == "default"
    assert set(names) == {
        "default",
        "fresh re-planning",
        "layout offset",
        "stochastic evaluation",
    }


def test_a_reading_keeps_its_runs_and_the_methods_without_its_switch(results: Path) -> None:
    data = load(results)
    fresh = under(data, Reading(replanning="fresh"))
    methods = fresh.runs.groupby("method").size().to_dict()
    # Fresh-set eff runs, and every run of the methods without re-planning (rs, trpo); none of
    # the pool-reading eff runs and none of the offset layout's.
    assert methods == {"eff-planner": 3, "rs-planner": 3, "trpo": 3}
    assert set(fresh.runs["task_options"]) == {"{}"}
    assert all(v.replanning == "pool" for v in fresh.runs["variant"] if v.replanning)
    offset = under(data, Reading(task_options='{"layout": "offset"}'))
    assert offset.runs.groupby("method").size().to_dict() == {"eff-planner": 3, "rs-planner": 3}


def test_a_readings_view_shares_the_groupings_and_reads_what_its_own_rows_give(
    results: Path,
) -> None:
    data = load(results)
    for reading in readings_in(data):
        view = under(data, reading)
        assert view.per_run is data.per_run  # grouped once for every reading
        # The same data grouped from the view's own rows only (a fresh grouping).
        own = dataclasses.replace(view, per_run=None)
        assert own.per_run is not data.per_run
        for run_id in view.runs["run_id"]:
            for name in ("teacher_goal_lengths", "learner_curve_rows", "learner_episode_rows"):
                shared, fresh = getattr(view, name).get(run_id), getattr(own, name).get(run_id)
                assert (shared is None) == (fresh is None), (name, run_id)
                if isinstance(shared, pd.DataFrame):
                    pd.testing.assert_frame_equal(
                        shared.reset_index(drop=True), fresh.reset_index(drop=True)
                    )
                elif shared is not None:
                    assert np.array_equal(shared, fresh), (name, run_id)
            assert (run_id in view.learning_curves) == (run_id in own.learning_curves)
            if run_id in own.learning_curves:
                a, b = view.learning_curves[run_id], own.learning_curves[run_id]
                assert np.array_equal(a.real_samples, b.real_samples)
                assert np.array_equal(a.returns, b.returns)


def test_readings_md_judges_each_claim_under_each_reading(results: Path) -> None:
    out = build_report(results, results / "report").parent
    table = pd.read_csv(out / "readings.csv").set_index("claim (paper)")
    goals = table.loc["The effective-action planner reaches the goal more often and in fewer steps"]
    # Two goals more per run, every seed alike: real, and within the ±5 that matters.
    assert goals["default"] == "2.0 [2.0, 2.0] supported (within ±5); P(better) 1.00"
    assert goals["fresh re-planning"] == "2.0 [2.0, 2.0] supported (within ±5); P(better) 1.00"
    assert goals["stochastic evaluation"] == "–"
    assert goals["layout offset"] == "-2.0 [-2.0, -2.0] opposite (within ±5); P(better) 0.00"
    jumpstart = table.loc["MB-TRPO has a jumpstart over TRPO (pothole)"]
    # Each run of MB-TRPO starts above each of TRPO's, and below under the other protocol.
    assert jumpstart["default"].endswith(" supported; P(better) 1.00")
    assert jumpstart["stochastic evaluation"].startswith("-60.0 [")
    assert jumpstart["stochastic evaluation"].endswith(" opposite; P(better) 0.00")
    assert jumpstart["layout offset"] == "no data"
    # Claims without data under any reading (HalfCheetah, MB-MF) are left out.
    assert not any("halfcheetah" in claim for claim in table.index)
    assert not any("MB-MF" in claim for claim in table.index)
    text = (out / "readings.md").read_text()
    assert "| claim (paper) |" in text and "stochastic evaluation" in text
    report = (out / "report.md").read_text()
    assert "The claims under each reading of the paper's open choices" in report
    checklist = pd.read_csv(out / "claims.csv")
    stochastic = checklist[checklist["where"] == "Fig. 8, stochastic evaluation"]
    # jumpstart, threshold on both axes, asymptote (last evaluations and at equal samples),
    # against TRPO and MB-MF
    assert len(stochastic) == 10


def test_a_reading_that_judges_nothing_is_left_out(tmp_path: Path) -> None:
    root = _dataset(tmp_path / "r")
    store = ResultStore.open(root)
    # Random shooting alone under the wall layout: no claim can be judged under it.
    wall = {"task_options.layout": "wall"}
    store.write_run(_run_row("rs-planner", 0, **wall), *_teacher("rs-planner", 0, 100.0, 1))
    table = readings_table(load(root))
    assert "layout wall" not in table.columns
    assert {"default", "layout offset"} <= set(table.columns)


def test_table1_under_each_reading_sits_beside_the_papers(tmp_path: Path) -> None:
    from mbtrpo.report.table1_readings import table1_by_reading

    root = _dataset(tmp_path / "r")
    # Random shooting alone under the wall layout: no Table I row for it.
    wall = {"task_options.layout": "wall"}
    ResultStore.open(root).write_run(
        _run_row("rs-planner", 0, **wall), *_teacher("rs-planner", 0, 100.0, 1)
    )
    numbers = table1_by_reading(load(root)).set_index("reading")
    # The stochastic protocol reads learners only; the wall layout lacks the other planner.
    assert list(numbers.index) == [
        "default",
        "fresh re-planning",
        "layout offset",
        "paper (Table I)",
    ]
    # Per run: eff 5 goals of 90-110 steps (mean 100), rs 3 of 140-160 (mean 150); the
    # fresh-set reading pairs its eff runs with the default's rs runs; offset swaps them.
    for reading, goals, steps in (
        ("default", (3.0, 5.0), (150.0, 100.0)),
        ("fresh re-planning", (3.0, 5.0), (150.0, 100.0)),
        ("layout offset", (5.0, 3.0), (100.0, 150.0)),
        ("paper (Table I)", (63.0, 129.0), (234.0, 114.0)),
    ):
        row = numbers.loc[reading]
        assert (row["goals_rs"], row["goals_eff"]) == goals, reading
        assert (row["steps_rs"], row["steps_eff"]) == pytest.approx(steps), reading
        assert row["goals_ratio"] == pytest.approx(goals[1] / goals[0])
    assert numbers.loc["layout offset", "seeds_eff"] == 3
    out = build_report(root, tmp_path / "report").parent
    text = (out / "table1_readings.md").read_text()
    assert "| paper (Table I) |  | 63 | 129 | 2.05 | 234 | 114 | 0.49 |" in text
    assert "| layout offset | 3 / 3 | 5.0 [5.0, 5.0] | 3.0 [3.0, 3.0] | 0.60 [0.60, 0.60] |" in text
    assert "Table I under each reading" in (out / "report.md").read_text()
    assert pd.read_csv(out / "table1_readings.csv")["reading"].tolist() == list(numbers.index)


def test_a_combined_reading_is_one_column_paired_with_the_runs_of_its_task_options(
    tmp_path: Path,
) -> None:
    # The reading the paper's Table I points to: the timed reward with fresh re-planning.
    # Random shooting has no re-planning, so the combined column compares the combined
    # effective-action runs with random shooting's timed-reward runs; the timed-reward column
    # (pool re-planning) is a reading of its own.
    timed = {"task_options.reward": "timed"}
    store = ResultStore.open(tmp_path / "r")
    for seed in range(3):
        store.write_run(_run_row("rs-planner", seed, **timed), *_teacher("rs-planner", seed, 1, 1))
        # Timed alone: eff no better than rs (3 goals per run each).
        store.write_run(
            _run_row("eff-planner", seed, **timed), *_teacher("rs-planner", seed, 100.0, 1)
        )
        # Timed with fresh re-planning: eff reaches the goal 5 times per run.
        store.write_run(
            _run_row("eff-planner", seed, **timed, **FRESH), *_teacher("eff-planner", seed, 200, 1)
        )
    data = load(tmp_path / "r")
    names = [reading.name for reading in readings_in(data)]
    assert "reward timed" in names and "reward timed, fresh re-planning" in names
    combined = under(data, Reading(task_options='{"reward": "timed"}', replanning="fresh"))
    assert combined.runs.groupby("method").size().to_dict() == {"eff-planner": 3, "rs-planner": 3}
    table = readings_table(data).set_index("claim (paper)")
    goals = table.loc["The effective-action planner reaches the goal more often and in fewer steps"]
    assert (
        goals["reward timed, fresh re-planning"]
        == "2.0 [2.0, 2.0] supported (within ±5); P(better) 1.00"
    )
    assert goals["reward timed"] == "0.00 [0.00, 0.00] equivalent; P(better) 0.50"
    from mbtrpo.report.table1_readings import table1_by_reading

    numbers = table1_by_reading(data).set_index("reading")
    row = numbers.loc["reward timed, fresh re-planning"]
    assert (row["goals_rs"], row["goals_eff"]) == (3.0, 5.0)
    assert (row["seeds_rs"], row["seeds_eff"]) == (3, 3)
