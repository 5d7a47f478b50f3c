"""The data behind the README's numbers is shipped, and regenerates them."""

from pathlib import Path

from mbtrpo.cli import main

DATA = Path(__file__).resolve().parent.parent / "data"


def test_the_replanning_readings_regenerate_the_readme_numbers(capsys) -> None:
    assert main(["check", str(DATA / "readings-replanning")]) == 0
    capsys.readouterr()
    assert main(["summary", str(DATA / "readings-replanning")]) == 0
    printed = capsys.readouterr().out
    # goals per run, goals (all runs), steps to goal: README "What depends on the choices ..."
    assert "| rs-planner | 3 | 30 | 110.3 ± 1.2 | 331 | 138.4 ± 14.4 |" in printed
    assert "| eff-planner | 3 | 30 | 130.3 ± 1.5 | 391 | 117.4 ± 10.4 |" in printed
    assert (
        "| eff-planner (fresh re-planning) | 3 | 30 | 151.3 ± 0.6 | 454 | 100.9 ± 6.4 |" in printed
    )


def test_the_rendered_episode_comes_from_a_shipped_run(capsys) -> None:
    run_id = "86a1d7e53a80c051"
    assert main(["evaluate", str(DATA / "pothole-episode"), run_id, "--episodes", "3"]) == 0
    assert "return 54.9 ± 0.4 over 3 episodes" in capsys.readouterr().out
