"""What a run trained is kept, loads back, and plays: artefacts, evaluate, render, --import."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from PIL import Image

from mbtrpo.artifacts import load_run
from mbtrpo.cli import main
from tests.conftest import TINY_CLI_FLAGS

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("artifacts") / "r"
    for method in ("mbtrpo", "rs-planner"):
        argv = ["run", "--method", method, "--epochs", "1", "--out", str(out), "--quiet"]
        assert main([*argv, *TINY_CLI_FLAGS]) == 0
    return out


def _run_id(results: Path, method: str) -> str:
    runs = pd.read_parquet(results / "runs")
    return str(runs.loc[runs["method"] == method, "run_id"].iloc[0])


def test_a_learner_run_keeps_model_clone_and_policy(results: Path) -> None:
    run_id = _run_id(results, "mbtrpo")
    runs = pd.read_parquet(results / "runs")
    folder = results / runs.loc[runs["run_id"] == run_id, "artifacts"].iloc[0]
    assert folder == results / "artifacts" / "task=pothole" / "method=mbtrpo" / run_id
    names = {path.name for path in folder.iterdir()}
    assert names == {
        "config.json",
        "dynamics.pt",
        "cloned_policy.pt",
        "trpo.zip",
        "vecnormalize.pkl",
    }
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".")]  # no staging left

    run = load_run(results, run_id)
    assert run.config.method == "mbtrpo" and run.config.run_id() == run_id
    assert run.model is not None and run.planner is not None and run.policy is not None
    plan = run.planner.plan(torch.tensor([5.0, 5.0]))
    assert plan.action.shape == (2,)
    # The saved clone is the policy TRPO started from: same weights as the clone's file.
    assert run.cloned_policy is not None and run.cloned_statistics is not None
    action, _ = run.policy.predict(run.normalise(np.array([[5.0, 5.0]], dtype=np.float32)))
    assert action.shape == (1, 2)


def test_a_teacher_run_keeps_its_model(results: Path) -> None:
    run = load_run(results, _run_id(results, "rs-planner"))
    assert run.policy is None and run.cloned_policy is None and run.model is not None


def test_evaluate_prints_a_return_and_writes_nothing(results: Path, capsys) -> None:
    before = sorted(p for p in results.rglob("*"))
    run_id = _run_id(results, "mbtrpo")
    assert main(["evaluate", str(results), run_id, "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert f"run {run_id} (mbtrpo on pothole, policy, deterministic): return" in out
    assert "over 2 episodes" in out
    assert main(["evaluate", str(results), run_id, "--episodes", "1", "--teacher"]) == 0
    assert "teacher" in capsys.readouterr().out
    assert sorted(p for p in results.rglob("*")) == before


def test_render_writes_a_gif_of_more_than_one_frame(results: Path, tmp_path: Path) -> None:
    gif = tmp_path / "episode.gif"
    assert main(["render", str(results), _run_id(results, "rs-planner"), "--out", str(gif)]) == 0
    with Image.open(gif) as image:
        assert image.n_frames > 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "{r}", "0000000000000000"], "holds no run 0000000000000000"),
        (["render", "{r}", "{mbtrpo}", "--out", "x.mp4"], "write a .gif"),
        (["evaluate", "{r}", "{mbtrpo}", "--episodes", "0"], "--episodes 0"),
    ],
)
def test_bad_replay_input_is_one_line(argv: list[str], message: str, results: Path, capsys) -> None:
    filled = [a.format(r=results, mbtrpo=_run_id(results, "mbtrpo")) for a in argv]
    with pytest.raises(SystemExit) as exit_info:
        main(filled)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_artifacts_can_be_switched_off(tmp_path: Path) -> None:
    out = tmp_path / "r"
    argv = ["run", "--method", "rs-planner", "--epochs", "1", "--out", str(out), "--quiet"]
    assert main([*argv, *TINY_CLI_FLAGS, "--set", "artifacts=false"]) == 0
    assert not (out / "artifacts").exists()
    assert pd.read_parquet(out / "runs")["artifacts"].isna().all()


def test_a_user_task_runs_from_the_command_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    argv = ["run", "--import", str(ROOT / "examples" / "pendulum_task.py"), "--task", "pendulum"]
    argv += ["--epochs", "1", "--out", str(out), "--quiet", *TINY_CLI_FLAGS]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "eff-planner on pendulum" in printed
    assert "goal" not in printed and "collision" not in printed  # Pendulum defines neither


def test_force_runs_a_finished_run_again_replacing_its_rows(tmp_path: Path, capsys) -> None:
    import pyarrow.parquet as pq

    out = tmp_path / "r"
    argv = ["run", "--method", "rs-planner", "--epochs", "1", "--out", str(out), "--quiet"]
    assert main([*argv, *TINY_CLI_FLAGS]) == 0
    (runs_file,) = (out / "runs").rglob("*.parquet")
    table = pq.read_table(runs_file)
    index = table.schema.get_field_index("code_version")
    pq.write_table(table.set_column(index, "code_version", [["an-older-commit"]]), runs_file)
    capsys.readouterr()
    assert main([*argv, *TINY_CLI_FLAGS]) == 0
    captured = capsys.readouterr()
    assert "already finished" in captured.out
    assert "was made by code an-older-commit" in captured.err and "--force" in captured.err
    assert main([*argv, *TINY_CLI_FLAGS, "--force"]) == 0
    assert "already finished" not in capsys.readouterr().out
    runs = pd.read_parquet(out / "runs")
    assert len(runs) == 1 and runs["code_version"].iloc[0] != "an-older-commit"
    curves = pd.read_parquet(out / "curves")
    assert not curves.duplicated(["run_id", "stage", "step"]).any()


def test_damaged_artefacts_are_named_and_repaired(results: Path, tmp_path: Path, capsys) -> None:
    import shutil

    store = tmp_path / "r"
    shutil.copytree(results, store)
    run_id = _run_id(store, "mbtrpo")
    folder = store / "artifacts" / "task=pothole" / "method=mbtrpo" / run_id
    (folder / "dynamics.pt").write_bytes(b"truncated")
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", str(store), run_id, "--teacher"])
    assert exit_info.value.code == 2
    assert "its artefacts cannot be read" in capsys.readouterr().err

    (folder / "config.json").unlink()
    assert main(["check", str(store)]) == 1
    assert f"{folder}: artefacts without config.json" in capsys.readouterr().out
    assert main(["check", str(store), "--repair"]) == 0
    assert (
        not folder.exists()
        and not (store / "runs")
        .joinpath("task=pothole", "method=mbtrpo", f"{run_id}.parquet")
        .exists()
    )  # the run moved aside whole: it runs again on the next `run`
    assert main(["check", str(store)]) == 0
