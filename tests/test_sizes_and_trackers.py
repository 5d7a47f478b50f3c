"""A sweep too large to build, and trackers that cannot track: one line and exit code 2, at once,
with nothing written and no run built (issue 47, items 6 and 8).

The servers here listen on 127.0.0.1 only, accept and never answer, and are closed by the test
that started them."""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

import mbtrpo.run.pipeline
import mbtrpo.sweep.files
from mbtrpo.sweep.files import MAX_RUNS, counted_runs
from tests.sweep_helpers import write_sweep
from tests.test_bad_inputs import ONE_RUN, TINY_RUN, _refused


@pytest.fixture
def silent_server(monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """``http://127.0.0.1:PORT``: accepts connections, reads nothing, never answers. The
    commands wait 1 s for an answer here instead of their 5 s (the refusal is the same)."""
    import mbtrpo.sweep.servers

    monkeypatch.setattr(mbtrpo.sweep.servers, "ANSWER_TIMEOUT_S", 1.0)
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


# -- a sweep's size, counted before its runs are built -----------------------------------------


def _billion(path: Path) -> Path:
    """A sweep file of about 24 KB whose one grid makes 10**9 runs."""
    grid = {"tasks": ["pothole"] * 1000, "methods": ["trpo"] * 1000, "seeds": list(range(1000))}
    path.write_text(yaml.safe_dump({"name": path.stem, "grids": [grid]}))
    return path


@pytest.mark.parametrize("dry_run", [True, False])
@pytest.mark.parametrize("included", [False, True])
def test_a_sweep_of_a_billion_runs_is_refused_before_any_is_built(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    no_work: None,
    dry_run: bool,
    included: bool,
) -> None:
    def built(*args: object, **kwargs: object) -> None:
        raise AssertionError("a run was built")

    monkeypatch.setattr(mbtrpo.sweep.files, "build_from_base", built)
    big = _billion(tmp_path / "big.yaml")
    assert big.stat().st_size < 30_000
    path = big
    if included:  # the size of every file it includes counts
        path = tmp_path / "outer.yaml"
        path.write_text(yaml.safe_dump({"name": "outer", "include": ["big.yaml"]}))
    argv = ["sweep", str(path), "--out", str(tmp_path / "out")]
    message = _refused([*argv, *(["--dry-run"] if dry_run else [])], capsys)
    assert f"its grids make 1,000,000,000 runs, at most {MAX_RUNS:,} in one sweep" in message
    assert not (tmp_path / "out").exists()


def test_the_count_is_each_grids_product_each_file_once(tmp_path: Path) -> None:
    three = {"tasks": ["pothole"], "methods": ["trpo", "mbmf", "mbtrpo"], "seeds": [0]}
    six = {"tasks": ["pothole"], "methods": ["trpo", "mbmf"], "seeds": [0, 1, 2]}
    write_sweep(tmp_path / "child.yaml", [six])
    write_sweep(tmp_path / "middle.yaml", [three], include=["child.yaml"])
    # child.yaml twice (directly and through middle.yaml): read, and counted, once.
    top = write_sweep(tmp_path / "top.yaml", [three], include=["middle.yaml", "child.yaml"])
    assert counted_runs(top) == 3 + 3 + 6
    loop = write_sweep(tmp_path / "loop.yaml", [three], include=["loop.yaml"])
    assert counted_runs(loop) == 3  # the loop itself is load_sweep's to name


# -- MLflow: a tracking server that accepts and never answers ----------------------------------


def test_run_with_a_silent_mlflow_server_is_one_line_within_seconds(
    silent_server: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    no_work: None,
) -> None:
    """It connects (the check before only connected: 472 s until MLflow gave up)."""
    pytest.importorskip("mlflow")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", silent_server)
    out = tmp_path / "out"
    message = _refused(["run", *TINY_RUN, "--track", "mlflow", "--out", str(out)], capsys)
    assert f"--track MLFLOW_TRACKING_URI {silent_server}: " in message
    assert "accepted the connection but did not answer within 1 s" in message
    assert not out.exists()


def test_a_sweep_with_a_silent_mlflow_server_is_refused_before_ray(
    silent_server: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    no_work: None,
) -> None:
    pytest.importorskip("mlflow")
    sweep = write_sweep(
        tmp_path / "s.yaml", [ONE_RUN], tracking=["mlflow"], mlflow_tracking_uri=silent_server
    )
    message = _refused(["sweep", str(sweep), "--out", str(tmp_path / "o")], capsys)
    assert "did not answer within 1 s" in message
    assert not (tmp_path / "o").exists()


# -- W&B: no key, or a key and no server --------------------------------------------------------


@pytest.fixture
def no_wandb_key(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No W&B key anywhere W&B looks: no variable, a home without a netrc, no settings."""
    pytest.importorskip("wandb")
    for name in ("WANDB_API_KEY", "WANDB_MODE", "WANDB_SETUP_API_KEY_HOOK", "NETRC"):
        monkeypatch.delenv(name, raising=False)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("WANDB_CONFIG_DIR", str(home / ".config" / "wandb"))
    monkeypatch.setenv("WANDB_DIR", str(tmp_path / "wandb-files"))


@pytest.mark.parametrize("command", ["sweep", "run"])
def test_wandb_without_a_key_is_one_line_before_ray_and_any_write(
    command: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_wandb_key: None,
    no_work: None,
) -> None:
    """A sweep ended in a traceback after Ray had started and written _tune/ and wandb/."""
    out = tmp_path / "o"
    if command == "sweep":
        sweep = write_sweep(tmp_path / "s.yaml", [ONE_RUN], tracking=["wandb"])
        argv = ["sweep", str(sweep), "--out", str(out)]
    else:
        argv = ["run", *TINY_RUN, "--track", "wandb", "--out", str(out)]
    message = _refused(argv, capsys)
    assert "wandb found no API key (set WANDB_API_KEY or run `wandb login`" in message
    assert not out.exists() and not (tmp_path / "wandb-files").exists()


@pytest.mark.parametrize("command", ["sweep", "run"])
def test_wandb_with_a_key_and_a_silent_server_is_one_line_within_seconds(
    command: str,
    silent_server: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    no_wandb_key: None,
    no_work: None,
) -> None:
    """107 s and three lines of W&B's own before the error."""
    monkeypatch.setenv("WANDB_API_KEY", "0" * 40)
    monkeypatch.setenv("WANDB_BASE_URL", silent_server)
    out = tmp_path / "o"
    if command == "sweep":
        sweep = write_sweep(tmp_path / "s.yaml", [ONE_RUN], tracking=["wandb"])
        argv = ["sweep", str(sweep), "--out", str(out)]
    else:
        argv = ["run", *TINY_RUN, "--track", "wandb", "--out", str(out)]
    message = _refused(argv, capsys)
    assert f"wandb's server {silent_server}: accepted the connection but did not answer" in message
    assert not out.exists()


def test_offline_wandb_needs_neither_key_nor_server(
    monkeypatch: pytest.MonkeyPatch, no_wandb_key: None
) -> None:
    from mbtrpo.sweep.tracking import wandb_problem

    monkeypatch.setenv("WANDB_MODE", "offline")
    assert wandb_problem(["wandb"]) is None
    assert wandb_problem(["tensorboard"]) is None
