"""The summary never merges runs of different settings into one line."""

from pathlib import Path

from mbtrpo.cli import main
from tests.conftest import TINY_CLI_FLAGS


def _run(out: Path, method: str, *sets: str) -> None:
    argv = ["run", "--method", method, "--epochs", "1", "--out", str(out), "--quiet"]
    extra = [arg for text in sets for arg in ("--set", text)]
    assert main([*argv, *TINY_CLI_FLAGS, *extra]) == 0


def test_runs_differing_in_a_setting_are_separate_lines(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    _run(out, "trpo", "learner.timesteps=256")
    _run(out, "trpo", "learner.timesteps=256", "learner.log_std_init=0.0")
    _run(out, "rs-planner")
    _run(out, "rs-planner", "dynamics.pretrain_epochs=6")
    capsys.readouterr()
    assert main(["summary", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| default | pothole | trpo | 1 |" in printed
    assert "| default | pothole | trpo (log std 0) | 1 |" in printed
    assert "| default | pothole | rs-planner [dynamics.pretrain_epochs=5] | 1 |" in printed
    assert "| default | pothole | rs-planner [dynamics.pretrain_epochs=6] | 1 |" in printed
