"""analysis/what_turns_the_learner.py: a transfer run's TRPO trained again from its kept clone."""

from pathlib import Path

import pytest

from mbtrpo.cli import main
from tests.conftest import TINY_CLI_FLAGS
from tests.test_artifacts import _run_id


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("warm-start") / "r"
    argv = ["run", "--method", "mbtrpo", "--epochs", "1", "--out", str(out), "--quiet"]
    assert main([*argv, *TINY_CLI_FLAGS]) == 0
    return out


def test_the_warm_start_analysis_replays_the_stored_learner(results: Path) -> None:
    # analysis/what_turns_the_learner.py trains a transfer run's TRPO again from its kept
    # clone: warm-started as the run was ("clone"), it must give the stored curve exactly;
    # from the clone's weights alone, or its statistics alone, TRPO starts elsewhere.
    from analysis.what_turns_the_learner import stored_returns, trained

    run_id = _run_id(results, "mbtrpo")
    again = trained(str(results), run_id, "clone", None)
    assert again["returns"] == stored_returns(str(results), run_id)
    assert again["gait"] == "unknown"  # Pothole names no gaits
    weights = trained(str(results), run_id, "weights", None)
    statistics = trained(str(results), run_id, "statistics", None)
    assert len(weights["returns"]) == len(statistics["returns"]) == len(again["returns"])
    assert weights["first_return"] != again["first_return"] != statistics["first_return"]
