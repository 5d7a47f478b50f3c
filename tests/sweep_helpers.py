"""Writing small sweep files, running them, and reading back what sweeps wrote; finding and
ending only the processes a test started (shared by the sweep tests of both executors)."""

import contextlib
import ipaddress
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import psutil
import yaml

REPO = Path(__file__).resolve().parent.parent

TINY_BASE: dict[str, Any] = yaml.safe_load((REPO / "sweeps" / "smoke.yaml").read_text())["base"]


def write_sweep(path: Path, grids: list[dict[str, Any]], **extra: Any) -> Path:
    """A sweep file with smoke.yaml's tiny settings and the given grids."""
    spec = {"name": path.stem, "base": TINY_BASE, "grids": grids, **extra}
    path.write_text(yaml.safe_dump(spec))
    return path


def table_counts(out: Path) -> dict[str, pd.Series]:
    """Rows per run id in each table (duplicates show up as counts above one)."""
    counts = {}
    for table in ("runs", "curves", "episodes"):
        frame = pd.read_parquet(out / table) if (out / table).exists() else pd.DataFrame()
        counts[table] = frame.groupby("run_id").size() if len(frame) else pd.Series(dtype=int)
    return counts


PYTHON = sys.executable
PLANNERS = {"tasks": ["pothole"], "methods": ["rs-planner", "eff-planner"]}


def run_sweep_cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [PYTHON, "-m", "mbtrpo", "sweep", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )


def assert_complete(out: Path, run_count: int, epochs: int = 2) -> None:
    counts = table_counts(out)
    assert len(counts["runs"]) == run_count and (counts["runs"] == 1).all()
    runs = pd.read_parquet(out / "runs")
    assert (runs["status"] == "ok").all(), runs[["method", "seed", "error"]]
    curves = pd.read_parquet(out / "curves")
    teacher = curves[curves["stage"] == "teacher"]
    per_run = teacher.groupby("run_id").size()
    assert (per_run == epochs).all()  # every epoch once: nothing lost, nothing duplicated
    assert not teacher.duplicated(["run_id", "step"]).any()


def rows_in_order(table: Path) -> pd.DataFrame:
    """A table's rows in a fixed order, without the wall times (the only non-deterministic
    column)."""
    frame = pd.read_parquet(table).drop(columns=["wall_time_s"], errors="ignore")
    keys = [column for column in ("run_id", "stage", "step", "episode") if column in frame]
    return frame.sort_values(keys).reset_index(drop=True)


def kill_tree(root_pid: int) -> None:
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


def is_loopback(ip: str) -> bool:
    """127.0.0.0/8 or ::1, also written as an IPv4-mapped IPv6 address (::ffff:127.0.0.1)."""
    address = ipaddress.ip_address(ip)
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        return address.ipv4_mapped.is_loopback
    return address.is_loopback


def bound_sockets(root_pid: int) -> dict[tuple[str, int], str]:
    """Every listening TCP socket and bound UDP socket of a process and its descendants now:
    (address, port) -> the owning process's command (program name and arguments, 300 characters)."""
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
            command = " ".join([Path(argv[0]).name, *argv[1:]])[:300] if argv else "?"
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        for connection in connections:
            listening = connection.status == psutil.CONN_LISTEN
            bound_udp = connection.type == socket.SOCK_DGRAM and connection.laddr
            if listening or bound_udp:
                found[(connection.laddr.ip, connection.laddr.port)] = command
    return found


def sweep_sampling_sockets(
    tmp_path: Path, *args: str
) -> tuple[int, str, dict[tuple[str, int], str]]:
    """Run `mbtrpo sweep` and sample, every 0.1 s while it runs, the sockets its process tree
    listens on (the driver, the GCS, raylet, agents and trial workers of its local Ray; never
    another Ray here): exit code, output, and every (address, port) -> process seen."""
    with (tmp_path / "stdout").open("w") as stdout, (tmp_path / "stderr").open("w") as stderr:
        driver = subprocess.Popen(
            [PYTHON, "-m", "mbtrpo", "sweep", *args],
            stdout=stdout,
            stderr=stderr,
            cwd=REPO,
            start_new_session=True,
        )
        seen: dict[tuple[str, int], str] = {}
        try:
            deadline = time.time() + 600
            while driver.poll() is None and time.time() < deadline:
                seen.update(bound_sockets(driver.pid))
                time.sleep(0.1)
            driver.wait(timeout=60)
        finally:
            kill_tree(driver.pid)  # on a timeout: the driver and its Ray, nothing else
    output = (tmp_path / "stdout").read_text() + (tmp_path / "stderr").read_text()
    return driver.returncode, output, seen


def long_planner_sweep(path: Path, epochs: int) -> Path:
    """Both tiny planners, seed 0, ``epochs`` epochs of 128 steps: trials long enough for a
    kill to land inside a run."""
    settings = {"teacher.epochs": epochs, "teacher.steps_per_epoch": 128}
    return write_sweep(path, [{**PLANNERS, "seeds": [0], "set": settings}])
