"""`mbtrpo summary`'s learner column on synthetic runs written through the real store."""

from pathlib import Path

from mbtrpo.report.summary import summary_table
from mbtrpo.results.store import ResultStore
from tests.test_report import GOAL_LENGTHS, _learner, _run_row, _teacher


def test_the_learners_final_return_is_each_runs_last_evaluation(tmp_path: Path) -> None:
    store = ResultStore.open(tmp_path / "r")
    for seed in range(3):
        # Stored out of order: the last evaluation is the one with the highest step.
        curves, episodes = _learner("trpo", seed, [0.0, 10.0, 30.0])
        store.write_run(_run_row("trpo", seed), curves[::-1], episodes)
    store.write_run(_run_row("rs-planner", 0), *_teacher("rs-planner", 0, 100.0, 1))
    table = summary_table(store).set_index("variant")
    # 30 + seed for seeds 0, 1, 2: mean 31, sample std 1.
    assert table.loc["trpo", "final learner return"] == "31.0 ± 1.0"
    assert table.loc["trpo", "learner steps"] == 2000
    assert table.loc["rs-planner", "final learner return"] == "–"
    assert table.loc["rs-planner", "learner steps"] == 0


def test_goals_and_collisions_are_blank_where_nothing_counted_them(tmp_path: Path) -> None:
    store = ResultStore.open(tmp_path / "r")
    # A teacher on Pothole counts goals and collisions; one on HalfCheetah (no goal or collision
    # predicate) records False and 0 for every episode, which are not measurements.
    store.write_run(_run_row("rs-planner", 0), *_teacher("rs-planner", 0, 100.0, 1))
    cheetah = _run_row("eff-planner", 0, task="halfcheetah")
    store.write_run(cheetah, *_teacher("eff-planner", 0, 100.0, 0))
    store.write_run(_run_row("trpo", 0), *_learner("trpo", 0, [0.0, 10.0]))
    table = summary_table(store).set_index(["task", "variant"])
    pothole = table.loc[("pothole", "rs-planner")]
    goals = len(GOAL_LENGTHS["rs-planner"])
    assert pothole["goals (all runs)"] == goals
    assert pothole["goals per run"] == f"{goals:.1f}"
    assert pothole["collisions per epoch"] == "1.0"
    for task, variant in (("halfcheetah", "eff-planner"), ("pothole", "trpo")):
        row = table.loc[(task, variant)]
        assert row["goals per run"] == row["goals (all runs)"] == "–", (task, variant)
        assert row["collisions per epoch"] == "–", (task, variant)
