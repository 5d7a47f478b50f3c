"""Bad input found by a probe: each gets one line ``mbtrpo: error: ...`` and exit code 2, before
any work, with nothing written; and valid input that used to be refused now works."""

import contextlib
import errno
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml

import mbtrpo.run.pipeline
from mbtrpo.cli import main
from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.results.store import ResultStore
from mbtrpo.run.method_rows import MethodRows
from mbtrpo.sweep.files import load_sweep
from mbtrpo.sweep.tracking import mlflow_store_problem
from tests.sweep_helpers import PLANNERS, REPO, write_sweep

ONE_RUN = {"tasks": ["pothole"], "methods": ["rs-planner"], "seeds": [0]}
TINY_RUN = ["--method", "rs-planner", "--epochs", "0", "--quiet"]


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run the CLI in-process; assert exit code 2 and one ``mbtrpo: error:`` line; return it.

    A command ends by ``SystemExit`` (``fail``) or returns its code (``report``)."""
    try:
        code = main(argv)
    except SystemExit as exit_:
        code = exit_.code  # type: ignore[assignment]
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mbtrpo: error: "), err
    return err[0]


@pytest.fixture
def stubbed_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """A run that computes nothing but writes its rows through the real store."""
    monkeypatch.setattr(mbtrpo.run.pipeline, "run_method", lambda *args, **kwargs: MethodRows())


class _Captured(Exception):
    pass


@pytest.fixture
def captured(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> list[ExperimentConfig]:
    """The configurations ``mbtrpo run`` would run; the run itself stops at once."""
    monkeypatch.chdir(tmp_path)  # the default --out, results/, is opened (not written) here
    configs: list[ExperimentConfig] = []

    def capture(config: ExperimentConfig, *args: object, **kwargs: object) -> None:
        configs.append(config)
        raise _Captured

    monkeypatch.setattr(mbtrpo.run.pipeline, "run_experiment", capture)
    return configs


def _tune_file(path: Path, **fields: Any) -> Path:
    spec: dict[str, Any] = {
        "name": path.stem,
        "method": "eff-planner",
        "base": {"teacher": {"epochs": 1}},
        "search_space": {"effective_action.horizon": {"type": "int", "low": 3, "high": 5}},
        "objective": {"metric": "teacher_goals"},
        "budget": {"trials": 1},
        **fields,
    }
    path.write_text(yaml.safe_dump(spec))
    return path


# -- 1. --out: symbolic links, scheme-like prefixes -------------------------------------------


@pytest.fixture
def links(tmp_path: Path) -> Path:
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    return tmp_path


@pytest.mark.parametrize("command", ["run", "sweep", "summary"])
@pytest.mark.parametrize(
    ("out", "message"),
    [
        ("dangling", "is a symbolic link to nothing"),
        ("dangling/sub", "is a symbolic link to nothing"),
        ("loop", "is a loop of symbolic links"),
        ("loop/sub", "is a loop of symbolic links"),
    ],
)
def test_an_out_through_a_broken_link_is_refused(
    command: str, out: str, message: str, links: Path, capsys, no_work
) -> None:
    argv = {
        "run": ["run", "--out", str(links / out), *TINY_RUN],
        "sweep": [
            "sweep",
            str(write_sweep(links / "s.yaml", [ONE_RUN])),
            "--out",
            str(links / out),
        ],
        "summary": ["summary", str(links / out)],
    }[command]
    before = sorted(links.iterdir())
    assert message in _refused(argv, capsys)
    assert sorted(links.iterdir()) == before
    assert not (links / "nowhere").exists()


def test_a_file_uri_through_a_broken_link_is_refused(links: Path, capsys, no_work) -> None:
    message = _refused(["run", "--out", f"file://{links}/dangling/sub", *TINY_RUN], capsys)
    assert message.endswith(f"{links / 'dangling'} is a symbolic link to nothing ({links}/nowhere)")


@pytest.mark.parametrize("command", ["run", "sweep"])
@pytest.mark.parametrize("out", ["s3:/bucket/x", "s3:bucket", "GS:/b/x", "gcs:/b", "file:/x"])
def test_a_uri_with_its_slashes_missing_is_refused(
    command: str, out: str, tmp_path: Path, capsys, no_work, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    sweep = write_sweep(tmp_path / "s.yaml", [ONE_RUN])
    argv = ["run", "--out", out, *TINY_RUN] if command == "run" else ["sweep", str(sweep)]
    if command == "sweep":
        argv += ["--out", out]
    message = _refused(argv, capsys)
    assert f"{out}: a mistyped URI?" in message and "://" in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]  # no `s3:` folder


@pytest.mark.parametrize(
    ("out", "message"),
    [
        ("", ": an empty argument"),  # refused with every other empty name, by the CLI
        ("  ", "'  ': an empty path; name a results directory or URI"),
        ("s3://bad bucket/x", "s3://bad bucket/x: 'bad bucket' is no bucket name"),
        ("gs://b/x", "gs://b/x: 'b' is no bucket name"),
        ("s3://-bucket/x", "'-bucket' is no bucket name"),
    ],
)
@pytest.mark.parametrize("command", ["run", "summary", "compact"])
def test_an_empty_path_or_a_malformed_bucket_is_refused_at_once(
    out: str, message: str, command: str, tmp_path: Path, capsys, no_work, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)  # an empty path must not be taken for the current folder
    argv = ["run", "--out", out, *TINY_RUN] if command == "run" else [command, out]
    assert message in _refused(argv, capsys)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out", ["foo://b/x", "exp://2024-12/out"])
def test_an_unknown_scheme_is_refused(out: str, capsys, no_work) -> None:
    assert "unknown scheme" in _refused(["run", "--out", out, *TINY_RUN], capsys)


@pytest.mark.parametrize("out", ["exp:2024-12/out", "C:/results", "exp:1"])
def test_a_colon_in_a_relative_out_is_a_local_folder(
    out: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys, stubbed_run
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--out", out, *TINY_RUN]) == 0
    runs = ResultStore(tmp_path / out).read("runs")
    assert runs["status"].tolist() == ["ok"]  # written where it was asked,
    assert [p.name for p in tmp_path.iterdir()] == [out.split("/")[0]]  # and nowhere else
    assert f"results in {out} " in capsys.readouterr().out


# -- 2. report --out ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tests.test_report import _dataset

    return _dataset(tmp_path_factory.mktemp("report") / "r", learners=False)


USER_FILES = {
    "report.md": "my notes",
    "fig4.png": "my figure",
    "table1.csv": "a,b",
    "claims.csv": "",
}


@pytest.mark.parametrize(
    "case",
    ["a file", "under a file", "user files", "the results dir", "its runs", "its quarantine"],
)
def test_a_report_never_overwrites_what_it_did_not_write(
    case: str, results: Path, tmp_path: Path, capsys
) -> None:
    (tmp_path / "a_file").write_text("mine")
    mine = tmp_path / "mine"
    mine.mkdir()
    for name, text in USER_FILES.items():
        (mine / name).write_text(text)
    out, message = {
        "a file": (tmp_path / "a_file", "is a file, not a folder"),
        "under a file": (tmp_path / "a_file" / "rep", "is a file, not a directory"),
        "user files": (mine, "holds files that no report wrote (no .mbtrpo-report)"),
        "the results dir": (results, "holds files that no report wrote"),
        # A new folder inside the store's own: its check then counted the report as leftovers.
        "its runs": (results / "runs" / "rep", "inside the store's own folder runs"),
        "its quarantine": (results / "_quarantine" / "rep", "own folder _quarantine"),
    }[case]
    before = sorted(results.rglob("*"))
    assert message in _refused(["report", str(results), "--out", str(out)], capsys)
    assert (tmp_path / "a_file").read_text() == "mine"
    assert {p.name: p.read_text() for p in mine.iterdir()} == USER_FILES
    assert sorted(results.rglob("*")) == before


def test_a_report_into_an_unwritable_folder_is_refused(
    results: Path, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    def read_only(*args: object, **kwargs: object) -> None:  # as root, chmod would not do
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "TemporaryFile", read_only)
    out = tmp_path / "read-only" / "rep"
    message = _refused(["report", str(results), "--out", str(out)], capsys)
    assert "is not writable (Read-only file system)" in message
    assert not out.exists() and not out.parent.exists()


def test_a_report_replaces_its_own_earlier_report(results: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "rep"
    assert main(["report", str(results), "--out", str(out)]) == 0
    assert (out / ".mbtrpo-report").is_file() and (out / "report.md").is_file()
    (out / "fig9.png").write_bytes(b"from an earlier report")  # its data has gone away since
    assert main(["report", str(results), "--out", str(out)]) == 0
    assert not (out / "fig9.png").exists() and (out / "report.md").is_file()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["report", str(results), "--out", str(empty)]) == 0  # an empty folder is fine


# -- 3. a config, sweep or tune file that is not a regular file --------------------------------


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
@pytest.mark.parametrize("command", ["run --config", "sweep", "tune"])
def test_a_fifo_without_a_writer_is_refused_not_waited_on(command: str, tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    done = subprocess.run(
        [sys.executable, "-m", "mbtrpo", *command.split(), str(fifo), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,  # a hang would end here: generous, since the machine may be busy
        cwd=REPO,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].endswith("fifo.yaml: a FIFO, not a regular file"), lines
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("path", ["/dev/zero", "/dev/null"])
def test_a_device_is_not_a_config_file(path: str, capsys, no_work) -> None:
    if not Path(path).exists():
        pytest.skip(f"no {path} here")
    assert f"config file {path}: a device" in _refused(["run", "--config", path], capsys)


# -- 4. a user's module that calls sys.exit() --------------------------------------------------


@pytest.mark.parametrize(
    "how", ["--import file", "--import module", "sweep imports", "tune imports"]
)
@pytest.mark.parametrize("code", ["3", "0", ""])
def test_a_module_that_exits_is_bad_input(
    how: str, code: str, tmp_path: Path, capsys, no_work, monkeypatch: pytest.MonkeyPatch
) -> None:
    name = f"exits_{abs(hash((how, code)))}"  # a fresh module: sys.modules keeps none of them
    (tmp_path / f"{name}.py").write_text(f"import sys\nsys.exit({code})\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    argv = {
        "--import file": ["run", "--import", f"{name}.py", "--out", str(out), *TINY_RUN],
        "--import module": ["run", "--import", name, "--out", str(out), *TINY_RUN],
        "sweep imports": [
            "sweep",
            str(write_sweep(tmp_path / "s.yaml", [ONE_RUN], imports=[f"{name}.py"])),
            "--out",
            str(out),
        ],
        "tune imports": ["tune", str(_tune_file(tmp_path / "t.yaml", imports=[f"{name}.py"]))],
    }[how]
    message = _refused(argv, capsys)
    assert name in message and f"SystemExit{': ' + code if code else ''}" in message
    assert not out.exists() and not (tmp_path / "results").exists()


# -- 5. booleans as numbers; a search space beyond a limit --------------------------------------


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"cpus_per_trial": True}, "cpus_per_trial: Input should be a valid number (got True)"),
        ({"gpus_per_trial": True}, "gpus_per_trial: Input should be a valid number (got True)"),
        ({"max_failures": True}, "max_failures: Input should be a valid integer (got True)"),
    ],
)
def test_a_boolean_is_no_number_in_a_sweep_file(
    fields: dict[str, Any], message: str, tmp_path: Path, capsys, no_work
) -> None:
    sweep = write_sweep(tmp_path / "s.yaml", [ONE_RUN], **fields)
    assert message in _refused(["sweep", str(sweep), "--out", str(tmp_path / "o")], capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"cpus_per_trial": 1e-7}, "cpus_per_trial 1e-07: below Ray's 0.0001"),
        ({"gpus_per_trial": 1e-7}, "gpus_per_trial 1e-07: a fraction of one GPU"),
        ({"gpus_per_trial": 1.5}, "gpus_per_trial 1.5: a fraction of one GPU"),
    ],
)
@pytest.mark.parametrize("kind", ["sweep", "tune"])
def test_a_resource_ray_cannot_represent_is_refused(
    fields: dict[str, Any], message: str, kind: str, tmp_path: Path, capsys, no_work
) -> None:
    # Before, `cpus_per_trial: 1e-7` was priced as 20,000,000 trials at a time.
    if kind == "sweep":
        path = write_sweep(tmp_path / "s.yaml", [ONE_RUN], **fields)
    else:
        path = _tune_file(tmp_path / "t.yaml", **fields)
    argv = [kind, str(path), "--out", str(tmp_path / "o")]
    assert message in _refused(argv, capsys)
    assert not (tmp_path / "o").exists()


HORIZON = "search_space.effective_action.horizon"


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"cpus_per_trial": True}, "cpus_per_trial: Input should be a valid number (got True)"),
        ({"scheduler": {"grace_period": True}}, "scheduler.grace_period: Input should be a valid"),
        ({"scheduler": {"reduction_factor": True}}, "scheduler.reduction_factor: Input should"),
        ({"budget": {"trials": True}}, "budget.trials: Input should be a valid integer"),
        (
            {"search_space": {"effective_action.horizon": {"type": "int", "low": True, "high": 5}}},
            f"{HORIZON}.low: Input should be a valid number (got True)",
        ),
        (
            {"search_space": {"effective_action.horizon": {"type": "int", "low": 3, "high": 2000}}},
            f"{HORIZON} high: effective_action.horizon: Input should be less than or equal to 1000",
        ),
        (
            {"search_space": {"effective_action.horizon": {"type": "int", "low": 0, "high": 5}}},
            f"{HORIZON} low: effective_action.horizon: Input should be greater than 0",
        ),
        (
            {"search_space": {"effective_action.horizon": {"type": "int", "low": 3, "high": 5.5}}},
            f"{HORIZON}: an int distribution needs whole numbers",
        ),
        (
            {
                "search_space": {
                    "effective_action.replanning": {
                        "type": "categorical",
                        "choices": ["pool", "fresh", "both"],
                    }
                }
            },
            "search_space.effective_action.replanning choice 'both': ",
        ),
        (
            {
                "search_space": {
                    "effective_action.initial_sequences": {"type": "int", "low": 10, "high": 90000},
                    "effective_action.horizon": {"type": "int", "low": 3, "high": 1000},
                }
            },
            "search_space: every range at its high end: effective_action: sequences × horizon",
        ),
        (
            {"method": "trpo", "objective": {"metric": "eval_return"}},
            f"{HORIZON}: every value gives the same run (method trpo never reads its section "
            "effective_action)",
        ),
        (
            {"search_space": {"artifacts": {"type": "categorical", "choices": [True, False]}}},
            "search_space.artifacts: every value gives the same run (it is not part of what a "
            "run computes)",
        ),
        (
            {"search_space": {"seed": {"type": "int", "low": 0, "high": 9}}},
            "search_space.seed: the tune file's seed sets it",
        ),
        (
            {"search_space": {HORIZON[13:]: {"type": "categorical", "choices": [3, 4, 3]}}},
            f"{HORIZON}: choices 3 and 3 repeat",
        ),
        (
            {"search_space": {"artifacts": {"type": "categorical", "choices": [1, True]}}},
            "search_space.artifacts: choices 1 and True repeat: Optuna tells choices apart by ==",
        ),
        (
            {
                "search_space": {
                    "dynamics.hidden_sizes": {"type": "categorical", "choices": [[16], [32]]}
                }
            },
            "search_space.dynamics.hidden_sizes: choice [16]: choices are single values",
        ),
    ],
)
def test_a_tune_file_is_refused_for_any_value_it_could_sample_badly(
    fields: dict[str, Any], message: str, tmp_path: Path, capsys, no_work
) -> None:
    path = _tune_file(tmp_path / "t.yaml", **fields)
    assert message in _refused(["tune", str(path), "--out", str(tmp_path / "o")], capsys)
    assert not (tmp_path / "o").exists()


# -- 6. a Pothole start inside the goal ----------------------------------------------------------


@pytest.mark.parametrize(
    "layout",
    [
        {"start": [44, 44]},  # the default goal (45, 45), radius 2
        {"start": [5, 5], "goal": [6, 6], "goal_radius": 1.5},
        {"start": [10, 10], "goal": [10, 10]},
    ],
)
@pytest.mark.parametrize("where", ["--set", "config file", "sweep file"])
def test_a_start_inside_the_goal_is_refused(
    layout: dict[str, Any], where: str, tmp_path: Path, capsys, no_work
) -> None:
    options = {"layout": layout}
    out = str(tmp_path / "o")
    if where == "--set":
        argv = ["run", "--set", f"task_options={options}", "--out", out, *TINY_RUN]
    elif where == "config file":
        (tmp_path / "c.yaml").write_text(yaml.safe_dump({"task_options": options}))
        argv = ["run", "--config", str(tmp_path / "c.yaml"), "--out", out, *TINY_RUN]
    else:
        sweep = write_sweep(tmp_path / "s.yaml", [{**ONE_RUN, "set": {"task_options": options}}])
        argv = ["sweep", str(sweep), "--out", out]
    assert "lies inside the goal" in _refused(argv, capsys)
    assert not (tmp_path / "o").exists()


def test_a_start_just_outside_the_goal_is_fine(captured: list[ExperimentConfig]) -> None:
    layout = "{layout: {start: [5, 5], goal: [6, 6], goal_radius: 1.4}}"  # 1.414 apart
    with pytest.raises(_Captured):
        main(["run", "--set", f"task_options={layout}", *TINY_RUN])
    assert captured[0].task_options["layout"]["goal_radius"] == 1.4


# -- 7. MLflow file stores ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("env", "in_file"),
    [
        ("file:/tmp/mlruns-x", None),
        ("file:///tmp/mlruns-x", None),
        ("/tmp/mlruns-x", None),
        (None, "mlruns-here"),
        (None, "file:./mlruns"),
    ],
)
def test_an_mlflow_file_store_is_refused_before_ray(
    env: str | None,
    in_file: str | None,
    tmp_path: Path,
    capsys,
    no_work,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pytest.importorskip("mlflow")
    monkeypatch.delenv("MLFLOW_ALLOW_FILE_STORE", raising=False)
    if env is None:
        monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    else:
        monkeypatch.setenv("MLFLOW_TRACKING_URI", env)
    extra = {"mlflow_tracking_uri": in_file} if in_file else {}
    sweep = write_sweep(tmp_path / "s.yaml", [ONE_RUN], tracking=["mlflow"], **extra)
    message = _refused(["sweep", str(sweep), "--out", str(tmp_path / "o")], capsys)
    assert "is a file store, which MLflow refuses unless MLFLOW_ALLOW_FILE_STORE=true" in message
    assert ("mlflow_tracking_uri" if in_file else "MLFLOW_TRACKING_URI") in message
    assert not (tmp_path / "o").exists()


def test_an_mlflow_store_mlflow_takes_passes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("MLFLOW_ALLOW_FILE_STORE", raising=False)
    assert mlflow_store_problem(["mlflow"], None, "results/x", remote=False) is None  # default
    assert mlflow_store_problem(["mlflow"], "sqlite:///m.db", "results/x", remote=False) is None
    assert mlflow_store_problem(["tensorboard"], "file:/x", "results/x", remote=False) is None
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    assert mlflow_store_problem(["mlflow"], "file:/x", "results/x", remote=False) is None


# -- 8. trial sizes this machine cannot hold, before a local Ray starts -------------------------


@pytest.mark.parametrize(
    ("command", "fields", "message"),
    [
        ("sweep", {"gpus_per_trial": 1}, "gpus_per_trial 1: this machine has 0 GPUs"),
        ("sweep", {"cpus_per_trial": 1000}, "cpus_per_trial 1000: this machine has"),
        ("tune", {"cpus_per_trial": 1000}, "cpus_per_trial 1000: this machine has"),
        ("tune", {"gpus_per_trial": 0.5}, "gpus_per_trial 0.5: this machine has 0 GPUs"),
    ],
)
def test_a_trial_this_machine_cannot_hold_is_refused_before_ray_starts(
    command: str,
    fields: dict[str, Any],
    message: str,
    tmp_path: Path,
    capsys,
    no_work,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "")  # Ray then counts no GPU, as on a CPU machine
    if command == "sweep":
        path = write_sweep(tmp_path / "s.yaml", [ONE_RUN], **fields)
        argv = ["sweep", str(path), "--out", str(tmp_path / "o"), "--executor", "ray"]
    else:
        argv = [
            "tune",
            str(_tune_file(tmp_path / "t.yaml", **fields)),
            "--out",
            str(tmp_path / "o"),
        ]
    assert message in _refused(argv, capsys)  # the fixture's ray.init would have raised
    assert not (tmp_path / "o").exists()


# -- 9. control characters in what the user names -----------------------------------------------


@pytest.mark.parametrize("text", ["a\nmbtrpo: error: fake", "a\rb", "a\x1b[2Jb"])
@pytest.mark.parametrize("command", ["run --out", "run --config", "sweep", "summary", "report"])
def test_a_control_character_stays_inside_one_line(
    text: str, command: str, tmp_path: Path, capsys, no_work
) -> None:
    name = str(tmp_path / text)
    argv = {
        "run --out": ["run", "--out", name, *TINY_RUN],
        "run --config": ["run", "--config", name, *TINY_RUN],
        "sweep": ["sweep", str(write_sweep(tmp_path / "s.yaml", [ONE_RUN])), "--out", name],
        "summary": ["summary", name],
        "report": ["report", str(tmp_path), "--out", name],
    }[command]
    message = _refused(argv, capsys)
    assert repr(text[1])[1:-1] in message  # shown escaped, never raw
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]  # nothing else written


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["run", "--out", "", *TINY_RUN], "--out"),
        (["run", "--config", "", *TINY_RUN], "--config"),
        (["run", "--tensorboard", "", *TINY_RUN], "--tensorboard"),
        (["run", "--import", "", *TINY_RUN], "--import"),
        (["sweep", ""], "FILE.yaml"),
        (["summary", ""], "RESULTS_DIR"),
        (["evaluate", "results", ""], "RUN_ID"),
    ],
)
def test_an_empty_name_is_refused(
    argv: list[str], flag: str, tmp_path: Path, capsys, no_work, monkeypatch
) -> None:
    # An empty path is the current folder to the OS: `--tensorboard ''` wrote its events there.
    monkeypatch.chdir(tmp_path)
    assert _refused(argv, capsys).endswith(f"{flag}: an empty argument")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("field", ["include", "imports"])
def test_a_control_character_in_a_sweep_file_stays_inside_one_line(
    field: str, tmp_path: Path, capsys, no_work
) -> None:
    entry = "x\nmbtrpo: error: fake" + (".yaml" if field == "include" else ".py")
    sweep = write_sweep(tmp_path / "s.yaml", [ONE_RUN], **{field: [entry]})
    assert "x\\nmbtrpo" in _refused(["sweep", str(sweep), "--out", str(tmp_path / "o")], capsys)


# -- 10. include loops -------------------------------------------------------------------------


def test_an_include_loop_names_its_chain(tmp_path: Path, capsys, no_work) -> None:
    a, b, c = (tmp_path / f"{name}.yaml" for name in "abc")
    write_sweep(a, [ONE_RUN], include=["b.yaml"])
    write_sweep(b, [], include=["c.yaml"])
    write_sweep(c, [], include=["b.yaml"])
    message = _refused(["sweep", str(a), "--out", str(tmp_path / "o")], capsys)
    assert message.endswith(f"sweep file {c}: include loop {b} -> {c} -> {b}")
    write_sweep(c, [], include=["a.yaml"])
    message = _refused(["sweep", str(a), "--out", str(tmp_path / "o")], capsys)
    assert message.endswith(f"include loop {a} -> {b} -> {c} -> {a}")
    write_sweep(a, [ONE_RUN], include=["a.yaml"])
    assert _refused(["sweep", str(a)], capsys).endswith(f"include loop {a} -> {a}")
    assert not (tmp_path / "o").exists()


def test_a_file_included_twice_is_no_loop(tmp_path: Path) -> None:
    write_sweep(tmp_path / "d.yaml", [ONE_RUN])
    write_sweep(tmp_path / "b.yaml", [], include=["d.yaml"])
    top = write_sweep(tmp_path / "a.yaml", [], include=["b.yaml", "d.yaml"])
    assert len(load_sweep(top).configs) == 1


# -- 11. scientific notation is a number ---------------------------------------------------------


@pytest.mark.parametrize(("text", "value"), [("1e-4", 1e-4), ("1E-4", 1e-4), ("1.5e-3", 1.5e-3)])
@pytest.mark.parametrize("where", ["--set", "config file", "sweep file", "tune file"])
def test_scientific_notation_is_a_float(
    text: str, value: float, where: str, tmp_path: Path, captured: list[ExperimentConfig]
) -> None:
    if where == "--set":
        with pytest.raises(_Captured):
            main(["run", "--set", f"dynamics.learning_rate={text}", *TINY_RUN])
        learning_rate = captured[0].dynamics.learning_rate
    elif where == "config file":
        (tmp_path / "c.yaml").write_text(f"dynamics:\n  learning_rate: {text}\n")
        with pytest.raises(_Captured):
            main(["run", "--config", str(tmp_path / "c.yaml"), *TINY_RUN])
        learning_rate = captured[0].dynamics.learning_rate
    elif where == "sweep file":
        path = tmp_path / "s.yaml"
        path.write_text(
            f"name: s\nbase: {{dynamics: {{learning_rate: {text}}}}}\n"
            f"grids: [{{tasks: [pothole], methods: [rs-planner], seeds: [0], "
            f"set: {{transfer.learning_rate: {text}}}}}]\n"
        )
        config = load_sweep(path).configs[0]
        assert config.transfer.learning_rate == value
        learning_rate = config.dynamics.learning_rate
    else:
        from mbtrpo.sweep.tune_file import load_tune_file

        path = _tune_file(tmp_path / "t.yaml")
        searched = f"  dynamics.learning_rate: {{type: float, low: {text}, high: 0.1}}\n"
        path.write_text(path.read_text().replace("search_space:\n", "search_space:\n" + searched))
        spec, _ = load_tune_file(path)
        learning_rate = spec.search_space["dynamics.learning_rate"].low or 0.0
    assert learning_rate == value and isinstance(learning_rate, float)


def test_a_large_exponent_is_read_as_the_number_it_is(capsys, no_work) -> None:
    message = _refused(["run", "--set", "dynamics.learning_rate=1.5e3", *TINY_RUN], capsys)
    assert "less than or equal to 1 (got 1500.0)" in message  # a number, out of range


# -- and: a bad --set is refused before torch loads ----------------------------------------------


def test_a_bad_seed_is_refused_before_torch_loads() -> None:
    code = (
        "import sys\nfrom mbtrpo.cli import main\n"
        "try:\n    main(['run', '--set', 'seed=-1'])\n"
        "except SystemExit as exit_:\n    print(exit_.code, 'torch' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert done.stdout.split() == ["2", "False"], done.stderr
    assert done.stderr.strip() == (
        "mbtrpo: error: seed: Input should be greater than or equal to 0 (got -1)"
    )


@pytest.mark.parametrize("name", ["tune_planner.yaml", "tune_transfer.yaml"])
def test_the_shipped_tune_files_pass_the_stricter_checks(name: str) -> None:
    from mbtrpo.sweep.tune_file import load_tune_file

    spec, space = load_tune_file(REPO / "sweeps" / name)
    assert set(space) == set(spec.search_space) and len(space) >= 2


def test_the_shipped_smoke_sweep_passes_the_stricter_checks(tmp_path: Path) -> None:
    assert len(load_sweep(REPO / "sweeps" / "smoke.yaml").configs) > 1
    assert len(load_sweep(write_sweep(tmp_path / "p.yaml", [{**PLANNERS, "seeds": [0]}])).configs)


@pytest.fixture
def silent_endpoint(monkeypatch: pytest.MonkeyPatch) -> Any:
    """An address on 127.0.0.1 that accepts connections and never answers. The first request
    waits 1 s for an answer here instead of its 5 s (the refusal is the same)."""
    import socket
    import threading

    import mbtrpo.results.filesystems

    monkeypatch.setattr(mbtrpo.results.filesystems, "FIRST_ANSWER_S", 1.0)
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(16)
    listener.settimeout(0.05)  # so that the thread sees the test end at once
    accepted: list[socket.socket] = []
    done = threading.Event()

    def accept() -> None:
        while not done.is_set():
            with contextlib.suppress(TimeoutError):
                accepted.append(listener.accept()[0])

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{listener.getsockname()[1]}"
    done.set()
    thread.join(5)
    listener.close()
    for connection in accepted:
        connection.close()


@pytest.mark.parametrize(
    ("variables", "uri", "what"),
    [
        ({"AWS_ENDPOINT_URL": "{address}"}, "s3://bucket/x", "the S3 endpoint"),
        ({"STORAGE_EMULATOR_HOST": "{address}"}, "gs://bucket/x", "the GCS emulator"),
    ],
)
def test_an_endpoint_that_never_answers_is_one_line_after_its_first_request(
    silent_endpoint: str,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    variables: dict[str, str],
    uri: str,
    what: str,
) -> None:
    """One request waits FIRST_ANSWER_S (5 s; 1 s here), not every retry its full timeout (97 s
    before)."""
    for name, value in variables.items():
        monkeypatch.setenv(name, value.format(address=silent_endpoint))
    monkeypatch.setenv("AWS_ACCESS_KEY_ID", "key")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "secret")
    monkeypatch.setenv("AWS_REGION", "us-east-1")
    message = _refused(["summary", uri], capsys)
    assert f"{what} {silent_endpoint} accepted the connection but did not answer" in message


LONG = "y" * 300


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["render", "data/pothole-episode", "86a1d7e53a80c051", "--out", f"{LONG}.gif"],
            f"--out {LONG}.gif: a name longer than 255 bytes",
        ),
        (
            ["run", "--tensorboard", LONG, "--out", "OUT", *TINY_RUN],
            f"{LONG}: a name longer than 255 bytes",
        ),
        (
            ["run", "--import", f"{LONG}.py", "--out", "OUT", *TINY_RUN],
            f"--import: cannot load {LONG}.py (a name longer than 255 bytes)",
        ),
    ],
)
def test_a_name_too_long_for_the_file_system_is_one_line(
    argv: list[str], message: str, tmp_path: Path, capsys, no_work
) -> None:
    argv = [str(tmp_path / "o") if arg == "OUT" else arg for arg in argv]
    assert message in _refused(argv, capsys)
    assert not (tmp_path / "o").exists()


def _store_with_marker(tmp_path: Path, text: str) -> Path:
    """A store folder whose format marker holds ``text``; returns the marker."""
    marker = tmp_path / "r" / "_mbtrpo.json"
    marker.parent.mkdir()
    marker.write_text(text)
    return marker


@pytest.mark.parametrize("version", ["true", '"1"', "1.0"])
def test_a_marker_whose_schema_version_is_no_integer_is_refused(
    version: str, tmp_path: Path, capsys
) -> None:
    text = f'{{"format": "mbtrpo-results", "schema_version": {version}}}'
    marker = _store_with_marker(tmp_path, text)
    message = _refused(["summary", str(marker.parent)], capsys)
    assert message.endswith(
        f"{marker}: schema_version {json.dumps(json.loads(version))} is not an integer"
    )


@pytest.mark.parametrize("command", ["summary", "check", "compact"])
def test_a_marker_nested_past_pythons_stack_is_one_line(
    command: str, tmp_path: Path, capsys
) -> None:
    # json.loads raises RecursionError, not ValueError, on this.
    marker = _store_with_marker(tmp_path, "[" * 100_000 + "]" * 100_000)
    message = _refused([command, str(marker.parent)], capsys)
    assert message.endswith(f"{marker} is unreadable or not JSON")


def test_a_folder_in_the_markers_place_is_named(tmp_path: Path, capsys) -> None:
    store = tmp_path / "r"
    (store / "_mbtrpo.json").mkdir(parents=True)
    message = _refused(["summary", str(store)], capsys)
    assert message.endswith(f"{store / '_mbtrpo.json'} is a folder, not the store's format marker")


@pytest.mark.parametrize("command", ["summary", "check", "compact"])
def test_a_named_pipe_in_the_markers_place_is_named_not_opened(
    command: str, tmp_path: Path, capsys
) -> None:
    # Opened, the pipe would block the reader for good; it used to read as "no _mbtrpo.json".
    store = tmp_path / "r"
    (store / "runs").mkdir(parents=True)
    os.mkfifo(store / "_mbtrpo.json")
    message = _refused([command, str(store)], capsys)
    assert message.endswith(
        f"{store / '_mbtrpo.json'} is not a regular file (a named pipe, socket or device), "
        "not the store's format marker"
    )


def test_check_takes_repair_or_upgrade_not_both(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["check", str(tmp_path), "--repair", "--upgrade"])
    assert exit_info.value.code == 2
    assert "not allowed with argument --repair" in capsys.readouterr().err


def test_an_episode_seed_beyond_a_runs_seeds_is_refused(capsys) -> None:
    argv = ["evaluate", "data/pothole-episode", "86a1d7e53a80c051", "--seed", str(2**31)]
    assert _refused(argv, capsys).endswith(f"--seed {2**31}: must be >= 0 and < {2**31}")


# -- A repeated flag: the last wins, said; a field of another kind: refused ------------------


@pytest.mark.parametrize(
    ("argv", "warning"),
    [
        (["report", "RESULTS", "--threshold", "pothole=5", "--threshold", "pothole=6"],
         "warning: --threshold pothole given twice: 6 replaces 5"),
    ],
)  # fmt: skip
def test_a_flag_given_twice_with_two_values_says_which_wins(
    argv: list[str], warning: str, results: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    # A repeated flag overrides (as --set does: a preset's, then one's own), said once.
    monkeypatch.setattr(mbtrpo.run.pipeline, "run_method", lambda *args, **kwargs: MethodRows())
    monkeypatch.chdir(tmp_path)
    argv = [str(results) if arg == "RESULTS" else arg for arg in argv]
    argv += ["--out", str(tmp_path / "out")]
    assert main(argv) == 0
    assert warning in capsys.readouterr().err.splitlines()


@pytest.mark.parametrize(
    ("distribution", "message"),
    [
        ({"type": "int", "low": 1, "high": 3, "choices": [1, 2]},
         "choices: an int distribution has low and high, not choices"),
        ({"type": "categorical", "choices": [3, 4], "low": 0},
         "low: a categorical distribution has choices only"),
        ({"type": "categorical", "choices": [3, 4], "log": True},
         "log: a categorical distribution has choices only"),
    ],
)  # fmt: skip
def test_a_tune_distribution_with_a_field_of_another_kind_is_refused(
    distribution: dict[str, Any], message: str, tmp_path: Path, capsys, no_work
) -> None:
    space = {"effective_action.horizon": distribution}
    path = _tune_file(tmp_path / "t.yaml", search_space=space)
    assert message in _refused(["tune", str(path), "--out", str(tmp_path / "out")], capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_behaviour_filter_key_the_task_does_not_measure_is_refused_before_work(
    command: str, tmp_path: Path, capsys, no_work, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A misspelt measure would match no teacher episode: found only after the teacher (an hour
    # on HalfCheetah) unless refused first.
    monkeypatch.chdir(tmp_path)
    setting = "transfer.behaviour_filter"
    if command == "run":
        argv = ["run", "--out", "out", "--method", "mbtrpo", "--quiet"]
        argv += ["--set", f"{setting}={{large_potole_side: 1}}"]
    else:
        grid = {"tasks": ["pothole"], "methods": ["mbtrpo"], "seeds": [0]}
        grid["set"] = {setting: {"large_potole_side": 1.0}}
        argv = ["sweep", str(write_sweep(tmp_path / "s.yaml", [grid])), "--out", "out"]
    message = _refused(argv, capsys)
    assert "transfer.behaviour_filter: task 'pothole' measures no 'large_potole_side'" in message
    assert "(its measures: pothole_steps, wall_contacts, large_pothole_side)" in message
    assert not (tmp_path / "out").exists()


def test_a_behaviour_filter_on_a_declared_measure_passes_the_check() -> None:
    from mbtrpo.tasks import behaviour_filter_problem

    assert behaviour_filter_problem("pothole", None, {"large_pothole_side": 1.0}) is None
    assert behaviour_filter_problem("halfcheetah", None, {"flipped_fraction": 0.0}) is None
    assert "measures no 'side'" in str(behaviour_filter_problem("halfcheetah", None, {"side": 1}))
