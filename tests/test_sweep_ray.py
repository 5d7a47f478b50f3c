"""Sweeps on a real Ray: local mode, `ray job submit` against a head on 127.0.0.1, faults.

These start real Ray processes (a local Ray per sweep, one head for the job test) and stop them.
"""

import contextlib
import ipaddress
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil

from tests.sweep_helpers import REPO, table_counts, write_sweep

PYTHON = sys.executable
RAY = str(Path(sys.executable).parent / "ray")
PLANNERS = {"tasks": ["pothole"], "methods": ["rs-planner", "eff-planner"]}


def _sweep(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [PYTHON, "-m", "mbtrpo", "sweep", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _assert_complete(out: Path, run_count: int, epochs: int = 2) -> None:
    counts = table_counts(out)
    assert len(counts["runs"]) == run_count and (counts["runs"] == 1).all()
    runs = pd.read_parquet(out / "runs")
    assert (runs["status"] == "ok").all(), runs[["method", "seed", "error"]]
    curves = pd.read_parquet(out / "curves")
    teacher = curves[curves["stage"] == "teacher"]
    per_run = teacher.groupby("run_id").size()
    assert (per_run == epochs).all()  # every epoch once: nothing lost, nothing duplicated
    assert not teacher.duplicated(["run_id", "step"]).any()


def _kill_tree(root_pid: int) -> None:
    """Kill a process and every descendant it has now (its own local Ray included): only what
    this test started, never another Ray on the machine."""
    try:
        root = psutil.Process(root_pid)
        tree = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return
    for process in tree:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.kill()
    psutil.wait_procs(tree, timeout=30)


def test_local_sweep_runs_every_trial_once(tmp_path: Path) -> None:
    path = write_sweep(tmp_path / "local.yaml", [{**PLANNERS, "seeds": [0, 1]}])
    out = tmp_path / "out"
    finished = _sweep(str(path), "--out", str(out))
    assert finished.returncode == 0, finished.stdout + finished.stderr
    assert "4 ok, 0 failed" in finished.stdout
    assert finished.stdout.count(": started") == 4  # a line per trial
    assert finished.stdout.count(": epoch 2: reward") == 4  # a line per teacher epoch
    _assert_complete(out, 4)
    runs = pd.read_parquet(out / "runs")
    assert runs["node_id"].notna().all()  # the Ray node that ran each trial
    assert (runs["artifacts"].notna()).all()

    again = _sweep(str(path), "--out", str(out))
    assert again.returncode == 2 and "pass --resume" in again.stderr
    resumed = _sweep(str(path), "--out", str(out), "--resume")
    assert resumed.returncode == 0 and "4 already finished, 0 to run" in resumed.stdout
    _assert_complete(out, 4)


def _is_loopback(ip: str) -> bool:
    """127.0.0.0/8 or ::1, also written as an IPv4-mapped IPv6 address (::ffff:127.0.0.1)."""
    address = ipaddress.ip_address(ip)
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        return address.ipv4_mapped.is_loopback
    return address.is_loopback


def _bound_sockets(root_pid: int) -> dict[tuple[str, int], str]:
    """Every listening TCP socket and bound UDP socket of a process and its descendants now:
    (address, port) -> the owning process's command (program name and arguments, 60 characters)."""
    found: dict[tuple[str, int], str] = {}
    try:
        root = psutil.Process(root_pid)
        tree = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return found
    for process in tree:
        try:
            connections = process.net_connections(kind="inet")
            argv = process.cmdline()
            command = " ".join([Path(argv[0]).name, *argv[1:]])[:60] if argv else "?"
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        for connection in connections:
            listening = connection.status == psutil.CONN_LISTEN
            bound_udp = connection.type == socket.SOCK_DGRAM and connection.laddr
            if listening or bound_udp:
                found[(connection.laddr.ip, connection.laddr.port)] = command
    return found


def test_a_local_sweep_listens_on_loopback_only(tmp_path: Path) -> None:
    # Sampled every 0.1 s while the sweep runs, over the sweep's own process tree: the driver,
    # the GCS, raylet, agents and trial workers of its local Ray (never another Ray here).
    path = write_sweep(tmp_path / "loopback.yaml", [{**PLANNERS, "seeds": [0]}])
    out = tmp_path / "out"
    with (tmp_path / "stdout").open("w") as stdout, (tmp_path / "stderr").open("w") as stderr:
        driver = subprocess.Popen(
            [PYTHON, "-m", "mbtrpo", "sweep", str(path), "--out", str(out)],
            stdout=stdout,
            stderr=stderr,
            cwd=REPO,
            start_new_session=True,
        )
        seen: dict[tuple[str, int], str] = {}
        try:
            deadline = time.time() + 300
            while driver.poll() is None and time.time() < deadline:
                seen.update(_bound_sockets(driver.pid))
                time.sleep(0.1)
            driver.wait(timeout=60)
        finally:
            _kill_tree(driver.pid)  # on a timeout: the driver and its Ray, nothing else
    output = (tmp_path / "stdout").read_text() + (tmp_path / "stderr").read_text()
    assert driver.returncode == 0, output[-3000:]
    commands = " ".join(seen.values())
    for server in ("gcs_server", "raylet", "DashboardAgent", "RuntimeEnvAgent", "ImplicitFunc"):
        assert server in commands, (server, seen)  # the sampling saw every kind of Ray process
    exposed = {
        f"{ip}:{port}": command for (ip, port), command in seen.items() if not _is_loopback(ip)
    }
    assert not exposed, exposed
    assert "2 ok, 0 failed" in output and "warning: the local Ray" not in output


def test_job_submit_to_a_local_head(tmp_path: Path) -> None:
    port, dashboard = _free_port(), _free_port()
    started = subprocess.run(
        [
            RAY,
            "start",
            "--head",
            "--node-ip-address",
            "127.0.0.1",
            "--port",
            str(port),
            "--dashboard-host",
            "127.0.0.1",
            "--dashboard-port",
            str(dashboard),
            "--num-cpus",
            "2",
            "--include-dashboard",
            "true",
            "--disable-usage-stats",
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert started.returncode == 0, started.stderr
    try:
        out = tmp_path / "submitted"
        job = subprocess.run(
            [
                RAY,
                "job",
                "submit",
                "--address",
                f"http://127.0.0.1:{dashboard}",
                "--working-dir",
                str(REPO),
                "--",
                PYTHON,
                "-m",
                "mbtrpo",
                "sweep",
                "sweeps/smoke.yaml",
                "--out",
                str(out),
            ],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=REPO,
        )
        assert job.returncode == 0, job.stdout[-3000:] + job.stderr[-3000:]
        assert "6 ok, 0 failed" in job.stdout
        assert f"on Ray (127.0.0.1:{port})" in job.stdout or "on Ray (" in job.stdout
        _assert_complete(out, 6)
    finally:
        subprocess.run([RAY, "stop"], capture_output=True, timeout=120)


def _trial_workers(driver_pid: int) -> list[psutil.Process]:
    """The Tune trial workers this sweep's driver started.

    Only the driver's own descendants count: a worker another Ray left behind (the job test's
    head, shutting down) also names itself ImplicitFunc, and killing it would prove nothing.
    """
    found = []
    for process in psutil.Process(driver_pid).children(recursive=True):
        try:
            command = " ".join(process.cmdline())
        except psutil.NoSuchProcess:
            continue
        if "ImplicitFunc.train" in command:  # inside its run, not starting up or idle
            found.append(process)
    return found


def test_a_killed_worker_is_retried_without_losing_or_duplicating_rows(tmp_path: Path) -> None:
    # Long enough (about 13 s a trial here) that the kill lands well inside a run: the tiny
    # planner runs one epoch in a third of a second.
    base_epochs = 40
    path = write_sweep(
        tmp_path / "kill.yaml",
        [
            {
                **PLANNERS,
                "seeds": [0],
                "set": {"teacher.epochs": base_epochs, "teacher.steps_per_epoch": 128},
            }
        ],
    )
    out = tmp_path / "out"
    driver = subprocess.Popen(
        [PYTHON, "-m", "mbtrpo", "sweep", str(path), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 240
        victims: list[psutil.Process] = []
        while time.time() < deadline and not victims:
            victims = _trial_workers(driver.pid)
            time.sleep(0.2)
        assert victims, "no trial worker appeared"
        time.sleep(1.0)  # let it get into its run
        victims[0].kill()
        stdout, stderr = driver.communicate(timeout=480)
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
    assert driver.returncode == 0, stdout[-2000:] + stderr[-2000:]
    assert "worker failed; retrying" in stdout
    _assert_complete(out, 2, epochs=base_epochs)


def test_a_killed_driver_is_finished_by_resume(tmp_path: Path) -> None:
    path = write_sweep(tmp_path / "driver.yaml", [{**PLANNERS, "seeds": [0, 1, 2]}])
    out = tmp_path / "out"
    driver = subprocess.Popen(
        [PYTHON, "-m", "mbtrpo", "sweep", str(path), "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=REPO,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 300
        while time.time() < deadline:
            finished = list((out / "runs").rglob("*.parquet")) if (out / "runs").exists() else []
            if finished:
                break
            time.sleep(0.2)
        assert finished, "no run finished before the deadline"
    finally:
        _kill_tree(driver.pid)  # the driver and the local Ray it started, nothing else
        driver.wait(timeout=30)
    done_before = len(table_counts(out)["runs"])
    assert 1 <= done_before < 6
    resumed = _sweep(str(path), "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr[-2000:]
    assert f"{done_before} already finished, {6 - done_before} to run" in resumed.stdout
    _assert_complete(out, 6)


def test_a_trial_that_fails_for_good_is_recorded_and_the_others_go_on(tmp_path: Path) -> None:
    path = write_sweep(
        tmp_path / "broken.yaml",
        [
            {"tasks": ["broken"], "methods": ["rs-planner"], "seeds": [0]},
            {"tasks": ["pothole"], "methods": ["rs-planner"], "seeds": [0]},
        ],
        imports=[str(REPO / "tests" / "fixtures" / "broken_task.py")],
    )
    out = tmp_path / "out"
    finished = _sweep(str(path), "--out", str(out))
    assert finished.returncode == 1, finished.stdout + finished.stderr
    assert "1 ok, 1 failed" in finished.stdout
    runs = pd.read_parquet(out / "runs").set_index("task")
    assert runs.loc["pothole", "status"] == "ok"
    assert runs.loc["broken", "status"] == "failed"
    assert "DoesNotExist" in runs.loc["broken", "error"]
