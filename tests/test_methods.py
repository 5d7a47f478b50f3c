"""The learner methods end to end: stages, honest sample counts, rows in the store."""

from pathlib import Path

import pandas as pd
import pytest

from mbtrpo.cli import main
from tests.conftest import TINY_CLI_FLAGS


@pytest.mark.parametrize(
    ("method", "critic"), [("trpo", False), ("mbmf", False), ("mbtrpo", False), ("mbtrpo", True)]
)
def test_learner_methods_run_end_to_end(method: str, critic: bool, tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    flags = [*TINY_CLI_FLAGS, "--set", f"learner.critic_pretraining={str(critic).lower()}"]
    code = main(
        [
            "run",
            "--task",
            "pothole",
            "--method",
            method,
            "--epochs",
            "2",
            "--out",
            str(out),
            "--quiet",
            *flags,
        ]
    )
    assert code == 0
    assert "learner eval return" in capsys.readouterr().out
    curves = pd.read_parquet(out / "curves")
    stages = set(curves["stage"])
    learner = curves[curves["stage"] == "learner"].sort_values("step")
    assert learner["learner_samples"].tolist() == [0, 256, 512]
    assert (learner["eval_episodes"] == 2).all() and learner["eval_return_mean"].notna().all()
    # Honest counting: all real samples = random data + planner steps + TRPO steps.
    teacher_samples = 0 if method == "trpo" else 300 + 2 * 48
    assert (learner["real_samples"] == teacher_samples + learner["learner_samples"]).all()
    if method == "trpo":
        assert stages == {"learner"}
    else:
        expected = {"pretrain", "teacher", "bc", "learner"} | ({"critic"} if critic else set())
        assert stages == expected
        bc = curves[curves["stage"] == "bc"]
        assert len(bc) == 3 and bc["bc_validation_loss"].notna().all()
    episodes = pd.read_parquet(out / "episodes")
    assert (episodes[episodes["stage"] == "learner"]["length"] > 0).all()
    assert pd.read_parquet(out / "runs")["status"].tolist() == ["ok"]


def test_mbmf_and_mbtrpo_are_taught_by_different_planners(tmp_path: Path, monkeypatch) -> None:
    import mbtrpo.teacher

    requested: list[str] = []
    real_make_planner = mbtrpo.teacher.make_planner

    def recording(method, *args, **kwargs):
        requested.append(method)
        return real_make_planner(method, *args, **kwargs)

    monkeypatch.setattr(mbtrpo.teacher, "make_planner", recording)
    out = tmp_path / "r"
    for method in ("mbmf", "mbtrpo"):
        assert (
            main(
                [
                    "run",
                    "--method",
                    method,
                    "--epochs",
                    "1",
                    "--out",
                    str(out),
                    "--quiet",
                    *TINY_CLI_FLAGS,
                    "--set",
                    "learner.timesteps=0",
                ]
            )
            == 0
        )
    assert requested == ["rs-planner", "eff-planner"]
    learner = pd.read_parquet(out / "curves").query("stage == 'learner'")
    assert learner["learner_samples"].tolist() == [0, 0]  # one evaluation each, no training
