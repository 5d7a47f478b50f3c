"""Checkpoints within a run: an interrupted run continues from its last checkpoint and ends with
the rows and the policy an uninterrupted run gives (mbtrpo.run.checkpoints, mbtrpo.core.checkpoint).
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import torch

import mbtrpo.run.checkpoints as checkpoints_module
from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.core.checkpoint import State
from mbtrpo.provenance import NOT_COMPUTING, code_version, source_fingerprint
from mbtrpo.results.check import check_store
from mbtrpo.results.store import ResultStore
from mbtrpo.run.checkpoints import FORMAT, RunCheckpoints
from mbtrpo.run.pipeline import run_experiment
from mbtrpo.run.progress import Progress
from tests.conftest import TINY, tiny_config
from tests.sweep_helpers import REPO

RESUMABLE = {
    "teacher.epochs": 4,
    "learner.timesteps": 2048,
    "learner.eval_every": 512,
    "checkpoints.learner_updates": 2,
}


def _frames(root: Path) -> dict[str, pd.DataFrame]:
    """Curves and episodes of a store, without wall times (which no two runs share)."""
    store = ResultStore.open(root, create=False)
    frames = {}
    for table in ("curves", "episodes"):
        frame = store.read(table).drop(columns=["wall_time_s"], errors="ignore")
        frames[table] = frame.sort_values(["stage", "run_id", *frame.columns[2:4]]).reset_index(
            drop=True
        )
    return frames


def _policy(root: Path) -> dict[str, torch.Tensor]:
    (file,) = root.glob("artifacts/*/*/*/trpo_policy.pt")
    state: dict[str, torch.Tensor] = torch.load(file, weights_only=True)["state_dict"]
    return state


def _assert_same_run(expected: Path, got: Path) -> None:
    want, have = _frames(expected), _frames(got)
    for table in want:
        assert len(want[table]) > 0
        pd.testing.assert_frame_equal(want[table], have[table])
    first, second = _policy(expected), _policy(got)
    assert first.keys() == second.keys()
    for name in first:
        assert torch.equal(first[name], second[name]), name


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Callable[[ExperimentConfig], Path]:
    """The store of ``config``'s uninterrupted run, made once per configuration."""
    made: dict[str, Path] = {}

    def store_of(config: ExperimentConfig) -> Path:
        key = f"{config.task}-{config.method}-{config.run_id()}"
        if key not in made:
            made[key] = tmp_path_factory.mktemp(key)
            run_experiment(config, ResultStore.open(made[key]))
        return made[key]

    return store_of


class _Stop(BaseException):
    """Stands for a kill right after a checkpoint was written."""


def _stopping_saver(stage: str, after: int) -> Callable[..., Callable[[State], None]]:
    original = RunCheckpoints.saver
    saved = {"count": 0}

    def saver(self: RunCheckpoints, name: str) -> Callable[[State], None]:
        save = original(self, name)

        def stopping(state: State) -> None:
            save(state)
            if name == stage:
                saved["count"] += 1
                if saved["count"] == after:
                    raise _Stop

        return stopping

    return saver


@pytest.mark.parametrize(
    ("method", "stage", "after"),
    [("mbtrpo", "teacher", 2), ("mbtrpo", "learner", 1), ("trpo", "learner", 2)],
)
def test_a_run_stopped_after_a_checkpoint_continues_to_the_uninterrupted_rows(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    uninterrupted: Callable[[ExperimentConfig], Path],
    method: str,
    stage: str,
    after: int,
) -> None:
    config = tiny_config(method=method, **RESUMABLE)

    stopped = tmp_path / "stopped"
    with monkeypatch.context() as patch:
        patch.setattr(RunCheckpoints, "saver", _stopping_saver(stage, after))
        with pytest.raises(_Stop):
            run_experiment(config, ResultStore.open(stopped))
    assert not ResultStore(stopped).is_finished(config.task, method, config.run_id())
    (file,) = stopped.glob(f"checkpoints/*/*/*/{stage}.pt")
    saved = torch.load(file, weights_only=True)
    assert saved["spent_s"][0] > 0 and saved["spent_s"][1] > 0
    saved["spent_s"] = [1e6, 5e5]  # as if the interrupted part had taken days
    torch.save(saved, file)

    lines: list[str] = []
    result = run_experiment(config, ResultStore.open(stopped), Progress(on_notice=lines.append))
    assert result.status == "ok"
    # The continued run's times count the interrupted part's.
    (row,) = ResultStore(stopped).read("runs").to_dict("records")
    assert 1e6 < row["wall_time_s"] < 1e6 + 600 and 5e5 < row["cpu_time_s"] < 5e5 + 600
    where = "after teacher epoch 2" if stage == "teacher" else "at learner step"
    assert len(lines) == 1 and where in lines[0], lines
    _assert_same_run(uninterrupted(config), stopped)
    assert not (stopped / "checkpoints").exists()  # a finished run keeps none
    assert check_store(stopped) == []


@pytest.mark.slow  # MuJoCo teacher and learner twice: ~40 s
def test_halfcheetah_continues_mid_episode_to_the_same_rows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """MuJoCo's simulator is rebuilt by replaying the episode's actions (1000-step episodes:
    the stop lands inside one)."""
    config = tiny_config(task="halfcheetah", method="mbtrpo", **RESUMABLE)
    run_experiment(config, ResultStore.open(tmp_path / "whole"))
    with monkeypatch.context() as patch:
        patch.setattr(RunCheckpoints, "saver", _stopping_saver("learner", 1))
        with pytest.raises(_Stop):
            run_experiment(config, ResultStore.open(tmp_path / "stopped"))
    run_experiment(config, ResultStore.open(tmp_path / "stopped"))
    _assert_same_run(tmp_path / "whole", tmp_path / "stopped")


def _stopped_teacher(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> ExperimentConfig:
    config = tiny_config(method="mbtrpo", **RESUMABLE)
    with monkeypatch.context() as patch:
        patch.setattr(RunCheckpoints, "saver", _stopping_saver("teacher", 1))
        with pytest.raises(_Stop):
            run_experiment(config, ResultStore.open(tmp_path))
    return config


def _rewrite(file: Path, change: Callable[[dict[str, Any]], None]) -> None:
    saved = torch.load(file, weights_only=True)
    change(saved)
    buffer = io.BytesIO()
    torch.save(saved, buffer)
    file.write_bytes(buffer.getvalue())


@pytest.mark.parametrize(
    ("damage", "said"),
    [
        (lambda file: file.write_bytes(b"not a torch file"), "is unreadable"),
        (  # the same commit (a dirty tree), other source: the fingerprint decides
            lambda file: _rewrite(file, lambda s: s.update(source="0" * 64)),
            "written by other code or package versions (source 00000000, this is ",
        ),
        (  # written before the fingerprint was kept, by another code version
            lambda file: _rewrite(file, lambda s: (s.pop("source"), s.update(code_version="v0"))),
            "written by mbtrpo v0, this is",
        ),
        (lambda file: _rewrite(file, lambda s: s.update(format="x")), "not an mbtrpo checkpoint"),
        (lambda file: _rewrite(file, lambda s: s.update(run_id="0" * 16)), "belongs to run"),
    ],
)
def test_a_checkpoint_that_does_not_fit_is_named_and_the_run_starts_over(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    uninterrupted: Callable[[ExperimentConfig], Path],
    damage: Callable[[Path], None],
    said: str,
) -> None:
    config = _stopped_teacher(tmp_path / "stopped", monkeypatch)
    (file,) = (tmp_path / "stopped").glob("checkpoints/*/*/*/teacher.pt")
    damage(file)
    lines: list[str] = []
    progress = Progress(on_notice=lines.append)
    assert run_experiment(config, ResultStore.open(tmp_path / "stopped"), progress).status == "ok"
    assert len(lines) == 1 and said in lines[0], lines
    _assert_same_run(uninterrupted(config), tmp_path / "stopped")


@pytest.mark.parametrize(
    "change",
    [
        # Another commit of the same source (documentation, data, tests): the fingerprint fits.
        lambda s: s.update(code_version="a-later-docs-commit"),
        # Written before the fingerprint was kept, by this code version.
        lambda s: s.pop("source"),
    ],
)
def test_a_checkpoint_of_the_same_source_goes_on_under_another_commit(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    uninterrupted: Callable[[ExperimentConfig], Path],
    change: Callable[[dict[str, Any]], None],
) -> None:
    config = _stopped_teacher(tmp_path / "stopped", monkeypatch)
    (file,) = (tmp_path / "stopped").glob("checkpoints/*/*/*/teacher.pt")
    _rewrite(file, change)
    lines: list[str] = []
    progress = Progress(on_notice=lines.append)
    assert run_experiment(config, ResultStore.open(tmp_path / "stopped"), progress).status == "ok"
    assert "continuing from its checkpoint after teacher epoch 1" in lines, lines
    _assert_same_run(uninterrupted(config), tmp_path / "stopped")


def test_the_source_fingerprint_follows_the_code_not_the_rest(tmp_path: Path) -> None:
    fingerprint = source_fingerprint.__wrapped__
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.py").write_text("y = 2\n")
    first = fingerprint(package)
    (package / "notes.md").write_text("documentation is not code")
    assert fingerprint(package) == first
    (package / "sub" / "b.py").write_text("y = 3\n")
    assert fingerprint(package) != first
    # A file moved is other code, even with the same bytes.
    (package / "sub" / "b.py").write_text("y = 2\n")
    (package / "sub" / "b.py").rename(package / "b.py")
    assert fingerprint(package) != first
    (package / "b.py").rename(package / "sub" / "b.py")
    assert fingerprint(package) == first
    # The report's code is left out (no run imports it), at the top only.
    (package / "report").mkdir()
    (package / "report" / "tables.py").write_text("t = 1\n")
    assert fingerprint(package) == first
    (package / "sub" / "report").mkdir()
    (package / "sub" / "report" / "tables.py").write_text("t = 1\n")
    assert fingerprint(package) != first
    shutil.rmtree(package / "sub" / "report")
    assert fingerprint(package) == first

    # A user's task module counts; a linked folder's code too.
    task = tmp_path / "my_task.py"
    task.write_text("def factory(): ...\n")
    with_task = fingerprint(package, (task,))
    assert with_task != first
    task.write_text("def factory(): return 1\n")
    assert fingerprint(package, (task,)) not in (first, with_task)
    elsewhere = tmp_path / "linked"
    elsewhere.mkdir()
    (elsewhere / "c.py").write_text("z = 1\n")
    (package / "linked").symlink_to(elsewhere)
    assert fingerprint(package) != first

    # Code it cannot read matches nothing, not even itself in another process.
    (package / "gone.py").symlink_to(tmp_path / "missing.py")
    assert fingerprint(package) != fingerprint(package)


def test_a_run_and_a_sweeps_trial_import_no_report_code(tmp_path: Path) -> None:
    # What lets the fingerprint leave the report out (mbtrpo.provenance.NOT_COMPUTING): a run of
    # every stage, in a process of its own, never imports it.
    script = (
        "import sys\n"
        "import mbtrpo.sweep.trial\n"
        "from mbtrpo.results.store import ResultStore\n"
        "from mbtrpo.run.pipeline import run_experiment\n"
        "from tests.conftest import tiny_config\n"
        "config = tiny_config(method='mbtrpo', **{'transfer.labels': 'top-k', "
        "'transfer.dagger_iterations': 1, 'transfer.dagger_rollouts': 1})\n"
        f"result = run_experiment(config, ResultStore.open({str(tmp_path / 'r')!r}))\n"
        "assert result.status == 'ok', result\n"
        "print(sorted(m for m in sys.modules if m.startswith(('mbtrpo.report', 'mbtrpo.cli'))))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=600, cwd=REPO
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stdout[-2000:]
    assert "report" in NOT_COMPUTING


def test_a_checkpoint_holds_plain_values_only_and_names_its_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = _stopped_teacher(tmp_path, monkeypatch)
    (file,) = tmp_path.glob("checkpoints/*/*/*/teacher.pt")
    saved = torch.load(file, weights_only=True)  # would raise for any pickled class
    assert saved["format"] == FORMAT and saved["run_id"] == config.run_id()
    assert saved["code_version"] == code_version()
    assert saved["source"] == source_fingerprint()
    assert len(saved["state"]["epochs"]) == 1


def test_check_names_checkpoints_of_a_finished_run_as_leftover(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = tiny_config(method="trpo", **RESUMABLE)
    store = ResultStore.open(tmp_path)
    monkeypatch.setattr(checkpoints_module.RunCheckpoints, "delete", lambda self: None)
    run_experiment(config, store)
    (problem,) = check_store(tmp_path)
    assert not problem.damage and "checkpoints of a finished run" in problem.line()
    # --repair moves the checkpoints aside, and them alone: the run stays whole and finished.
    from mbtrpo.results.repair import quarantine

    (moved,) = quarantine(tmp_path, [problem])
    assert moved[0] == problem.path
    assert store.is_finished(config.task, config.method, config.run_id())
    assert check_store(tmp_path) == []


def test_checkpoint_settings_leave_the_run_id_alone_and_off_writes_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = tiny_config(method="trpo", **{**RESUMABLE, "checkpoints.enabled": False})
    other = tiny_config(method="trpo", **{**RESUMABLE, "checkpoints.learner_updates": 7})
    assert config.run_id() == other.run_id() == tiny_config(method="trpo", **RESUMABLE).run_id()
    monkeypatch.setattr(RunCheckpoints, "saver", _stopping_saver("learner", 1))
    assert run_experiment(config, ResultStore.open(tmp_path)).status == "ok"  # never stopped
    assert not (tmp_path / "checkpoints").exists()


def _wait_for(out: Path, pattern: str, process: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + 240
    while not list(out.glob(pattern)):
        assert process.poll() is None, "the run ended before its checkpoint was seen"
        assert time.monotonic() < deadline, "no checkpoint within 240 s"
        time.sleep(0.02)


def _run_command(out: Path, settings: dict[str, Any]) -> list[str]:
    flags = [arg for key, value in settings.items() for arg in ("--set", f"{key}={value}")]
    return [
        sys.executable,
        "-m",
        "mbtrpo",
        "run",
        "--method",
        "mbtrpo",
        "--out",
        str(out),
        "--quiet",
        *flags,
    ]


def test_mbtrpo_run_killed_in_the_teacher_and_in_the_learner_ends_with_the_uninterrupted_rows(
    tmp_path: Path,
) -> None:
    """SIGKILL, as a preempted machine: once in the teacher, once in the learner."""
    settings = {
        **TINY,
        **RESUMABLE,
        "teacher.epochs": 8,
        "learner.timesteps": 4096,
        "checkpoints.learner_updates": 1,
    }
    config = tiny_config(method="mbtrpo", **settings)
    run_experiment(config, ResultStore.open(tmp_path / "whole"))

    out = tmp_path / "killed"
    command = _run_command(out, settings)
    said = []
    for stage in ("teacher", "learner"):
        process = subprocess.Popen(
            command, text=True, stderr=subprocess.PIPE, start_new_session=True
        )
        try:
            _wait_for(out, f"checkpoints/*/*/*/{stage}.pt", process)
        finally:
            os.killpg(process.pid, signal.SIGKILL)
            _, stderr = process.communicate(timeout=60)
        said.append(stderr)
    finished = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert finished.returncode == 0, finished.stderr
    assert "continuing from its checkpoint after teacher epoch" in said[1], said[1][-2000:]
    assert "continuing from its checkpoint at learner step" in finished.stderr, finished.stderr
    _assert_same_run(tmp_path / "whole", out)
    assert not (out / "checkpoints").exists()


def test_a_folder_in_a_checkpoints_place_is_named_by_check_and_fails_the_run_at_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from mbtrpo.cli import main

    config = _stopped_teacher(tmp_path, monkeypatch)
    (file,) = tmp_path.glob("checkpoints/*/*/*/teacher.pt")
    file.unlink()
    file.mkdir()  # a save would fail on it, after the work
    (problem,) = check_store(tmp_path)
    assert not problem.damage and problem.line().endswith("a checkpoint that is not a file")
    result = run_experiment(config, ResultStore.open(tmp_path))
    assert result.status == "failed"
    assert f"checkpoint {file} is not a file" in str(result.error)
    assert main(["check", str(tmp_path), "--repair"]) == 0
    assert not file.exists() and "sound" in capsys.readouterr().out
    assert run_experiment(config, ResultStore.open(tmp_path), force=True).status == "ok"


def test_a_user_tasks_module_is_part_of_its_checkpoints_source() -> None:
    from mbtrpo.run.pipeline import _checkpoints
    from mbtrpo.sweep.files import import_task_modules
    from mbtrpo.tasks.base import task_source_file

    import_task_modules(["examples/pendulum_task.py"], REPO)
    assert task_source_file("pendulum") == (REPO / "examples" / "pendulum_task.py").resolve()
    config = tiny_config(task="pendulum", method="rs-planner")
    kept = _checkpoints(config, ResultStore(Path("/nonexistent")), config.run_id(), None)
    assert kept is not None and kept.source != source_fingerprint()
    # A built-in task's code is the package's own.
    builtin = tiny_config(method="rs-planner")
    kept = _checkpoints(builtin, ResultStore(Path("/nonexistent")), builtin.run_id(), None)
    assert kept is not None and kept.source == source_fingerprint()


def test_a_user_tasks_whole_package_is_part_of_its_checkpoints_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The factory's module imports its environment from a sibling module: a change there
    # changes what the run computes, so it must change the fingerprint too.
    import importlib

    from mbtrpo.tasks import base
    from mbtrpo.tasks.base import task_source_files

    package = tmp_path / "mytasks_fp"
    (package / "envs").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "envs" / "__init__.py").write_text("")
    (package / "envs" / "physics.py").write_text("GRAVITY = 9.81\n")
    (package / "factory.py").write_text(
        "from mbtrpo.tasks import Task, register_task\n"
        "from mytasks_fp.envs.physics import GRAVITY\n\n\n"
        "def build() -> Task:\n"
        "    return Task(name='fp-task', env_id='Pendulum-v1', reward=None)\n\n\n"
        "register_task('fp-task', build)\n"
    )
    (tmp_path / "lone_task_fp.py").write_text(
        "from mbtrpo.tasks import register_task\n\n\nregister_task('lone-task', lambda: None)\n"
    )
    # A linked folder is followed; an editor's lock file (a dangling hidden link) is not code.
    (tmp_path / "shared_fp").mkdir()
    (tmp_path / "shared_fp" / "terrain.py").write_text("FRICTION = 0.4\n")
    (package / "linked").symlink_to(tmp_path / "shared_fp", target_is_directory=True)
    (package / ".#factory.py").symlink_to("user@host.1234")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(base, "_REGISTRY", dict(base._REGISTRY))  # registered for this test only
    for name in ("mytasks_fp", "mytasks_fp.factory", "lone_task_fp"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    importlib.import_module("mytasks_fp.factory")
    importlib.import_module("lone_task_fp")

    files = task_source_files("fp-task")
    assert [path.relative_to(tmp_path.resolve()).as_posix() for path in files] == [
        "mytasks_fp/__init__.py",
        "mytasks_fp/envs/__init__.py",
        "mytasks_fp/envs/physics.py",
        "mytasks_fp/factory.py",
        "shared_fp/terrain.py",  # through mytasks_fp/linked
    ]
    # A module of no package: its own file alone.
    assert task_source_files("lone-task") == ((tmp_path / "lone_task_fp.py").resolve(),)
    before = source_fingerprint.__wrapped__(task_files=files)
    assert not before.startswith("unreadable")
    (package / "envs" / "physics.py").write_text("GRAVITY = 1.62\n")
    assert source_fingerprint.__wrapped__(task_files=files) != before


def test_check_names_a_checkpoint_no_run_could_continue_from(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from mbtrpo.cli import main

    config = _stopped_teacher(tmp_path, monkeypatch)
    (file,) = tmp_path.glob("checkpoints/*/*/*/teacher.pt")
    assert check_store(tmp_path) == []  # a checkpoint its run continues from
    # Written by other code: a note, not a leftover (the code that wrote it continues from it).
    _rewrite(file, lambda s: s.update(source="0" * 64))
    assert check_store(tmp_path) == []
    assert f"note: checkpoint {file} was written by other code" in capsys.readouterr().err
    _rewrite(file, lambda s: s.update(run_id="0" * 16))
    (problem,) = check_store(tmp_path)
    assert not problem.damage and problem.path.local == file
    assert "belongs to run '0000000000000000', not its folder's" in problem.line()
    assert problem.line().endswith("its run would start over")
    file.write_bytes(b"not a torch file")
    (problem,) = check_store(tmp_path)
    assert "a checkpoint that is unreadable" in problem.line()
    assert main(["check", str(tmp_path), "--repair"]) == 0
    assert not file.exists() and "sound" in capsys.readouterr().out
    assert run_experiment(config, ResultStore.open(tmp_path)).status == "ok"
