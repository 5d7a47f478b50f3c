"""The result store at sweep scale: each reading command's wall time against a plain read.

Builds synthetic stores of N runs (100 / 1,000 / 10,000 by default) by copying a shipped store's
finished runs (``data/readings`` by default): run i is source run ``i mod M`` with seed
``1,000,000 + i``, so its configuration, and hence its run id, is new and its own (stores built
before 2026-12-17's compact rows used ``source seed + 1000 + i``, which repeats an id now and
then: their "1,000 runs" hold 940); its rows are written through
:meth:`mbtrpo.results.ResultStore.write_run`, as a sweep writes them. Then, per size, it times
(wall seconds, each command in its own process, as a user runs it)

- ``mbtrpo check STORE``, ``mbtrpo summary STORE`` and ``mbtrpo report STORE --out TMP``;
- ``mbtrpo compact STORE``, then ``summary`` and ``report`` again, reading from the compact;
- the floor: ``pyarrow.dataset`` reading the three tables whole (hive partitioning, threads),
  in its own process too (Python and pyarrow start-up included, as in the commands);

and prints each command's ratio to the floor. ``--s3`` does the same against moto's S3 server on
127.0.0.1 (started and stopped by this script; the store uploaded first), where every file is a
request. The last line is a JSON object of every number and the CPU.

    python benchmarks/store_scale.py [--sizes 100 1000 10000] [--source data/readings] [--s3]
                                     [--skip-report-above N]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mbtrpo.provenance import cpu_description
from mbtrpo.results.compact import COMPACT

REPO = Path(__file__).resolve().parent.parent
FLOOR = """
import sys, pyarrow.dataset as ds, pyarrow.fs as fs
root = sys.argv[1]
filesystem, path = fs.FileSystem.from_uri(root) if "://" in root else (None, root)
for table in ("runs", "curves", "episodes"):
    ds.dataset(f"{path}/{table}", format="parquet", partitioning="hive",
               filesystem=filesystem).to_table(use_threads=True)
"""


def build_store(source: Path, runs: int, out: Path) -> None:
    """``runs`` copies of ``source``'s finished runs in a new store at ``out`` (see above)."""
    import pandas as pd

    from mbtrpo.config import ExperimentConfig
    from mbtrpo.results import ResultStore

    origin = ResultStore(source)
    finished = origin.read("runs")
    finished = finished[finished["status"] == "ok"].reset_index(drop=True)
    tables = {name: origin.read(name) for name in ("curves", "episodes")}
    by_run = {name: dict(tuple(frame.groupby("run_id"))) for name, frame in tables.items()}
    store = ResultStore.open(out)
    for index in range(runs):
        row = finished.iloc[index % len(finished)].to_dict()
        stored = json.loads(str(row["config"]))
        stored["seed"] = 1_000_000 + index  # one seed per run: no two runs share an id
        new = ExperimentConfig.from_stored(json.dumps(stored))
        old_id = str(row["run_id"])
        row.update(run_id=new.run_id(), seed=new.seed, config=json.dumps(stored))
        row = {key: (None if _missing(value) else value) for key, value in row.items()}
        parts = {}
        for name in ("curves", "episodes"):
            frame = by_run[name].get(old_id, pd.DataFrame())
            frame = frame.drop(columns=["task", "method", "run_id"], errors="ignore")
            parts[name] = [
                {key: (None if _missing(value) else value) for key, value in record.items()}
                for record in frame.to_dict("records")
            ]
        store.write_run(row, parts["curves"], parts["episodes"])


def _missing(value: object) -> bool:
    try:
        return bool(value != value)  # NaN and NaT
    except (TypeError, ValueError):
        return False


def timed(command: list[str], env: dict[str, str]) -> float:
    """Wall seconds of ``command`` (which must succeed)."""
    started = time.perf_counter()
    finished = subprocess.run(command, capture_output=True, text=True, env=env, timeout=3600)
    seconds = time.perf_counter() - started
    if finished.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed: {finished.stderr.strip()[-500:]}")
    return seconds


COMMANDS = ("check", "summary", "report", "compact", "summary_compacted", "report_compacted")


def measure(root: str, env: dict[str, str], with_report: bool) -> dict[str, float]:
    """Each command's seconds on the store at ``root`` and their ratios to the floor: first on
    the files alone, then ``mbtrpo compact`` and the reading commands again on the compact."""
    mbtrpo = [sys.executable, "-m", "mbtrpo"]
    result = {"floor_s": timed([sys.executable, "-c", FLOOR, root], env)}
    result["check_s"] = timed([*mbtrpo, "check", root], env)
    result["summary_s"] = timed([*mbtrpo, "summary", root], env)
    if with_report:
        with tempfile.TemporaryDirectory() as report:
            result["report_s"] = timed([*mbtrpo, "report", root, "--out", report], env)
    result["compact_s"] = timed([*mbtrpo, "compact", root], env)
    result["summary_compacted_s"] = timed([*mbtrpo, "summary", root], env)
    with tempfile.TemporaryDirectory() as report:
        result["report_compacted_s"] = timed([*mbtrpo, "report", root, "--out", report], env)
    for name in COMMANDS:
        if f"{name}_s" in result:
            result[f"ratio_{name}_over_floor"] = result[f"{name}_s"] / result["floor_s"]
    return result


def _cell(row: dict[str, float], name: str) -> str:
    if f"{name}_s" not in row:
        return "-"
    return f"{row[f'{name}_s']:.1f} s ({row[f'ratio_{name}_over_floor']:.1f}×)"


def _moto(work: Path) -> tuple[subprocess.Popen[bytes], dict[str, str]]:
    """moto's S3 server on a free loopback port, in its own process group."""
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = subprocess.Popen(
        [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    env = {
        **os.environ,
        "AWS_ENDPOINT_URL": f"http://127.0.0.1:{port}",
        "AWS_ACCESS_KEY_ID": "testing",
        "AWS_SECRET_ACCESS_KEY": "testing",
        "AWS_REGION": "us-east-1",
        "AWS_EC2_METADATA_DISABLED": "true",
        "AWS_CONFIG_FILE": str(work / "none"),
        "AWS_SHARED_CREDENTIALS_FILE": str(work / "none"),
    }
    for _ in range(100):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            time.sleep(0.1)
    return server, env


def upload(local: Path, uri: str, env: dict[str, str]) -> None:
    """Copy the store at ``local`` to ``uri`` (bucket created) with pyarrow's filesystems."""
    code = (
        "import os, sys, pyarrow.fs as fs\n"
        "s3 = fs.S3FileSystem(endpoint_override=os.environ['AWS_ENDPOINT_URL'],\n"
        "                     allow_bucket_creation=True)\n"
        "key = sys.argv[2].removeprefix('s3://')\n"
        "s3.create_dir(key.split('/')[0])\n"
        "fs.copy_files(sys.argv[1], key, destination_filesystem=s3, use_threads=True)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(local), uri], check=True, env=env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10_000])
    parser.add_argument("--source", type=Path, default=REPO / "data" / "readings")
    parser.add_argument("--s3", action="store_true", help="also against moto's S3 on loopback")
    parser.add_argument(
        "--skip-report-above",
        type=int,
        default=10**9,
        help="no report of the files alone for larger stores (the compacted one always runs)",
    )
    parser.add_argument(
        "--work", type=Path, help="where the stores are built (default: a temp dir)"
    )
    args = parser.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="store-scale-"))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    rows = []
    server = None
    try:
        if args.s3:
            server, s3_env = _moto(work)
            s3_env["PYTHONPATH"] = str(REPO)
        for size in args.sizes:
            local = work / f"store-{size}"
            if not local.exists():
                started = time.perf_counter()
                build_store(args.source, size, local)
                print(f"built {size} runs in {time.perf_counter() - started:.0f} s", flush=True)
            shutil.rmtree(local / COMPACT, ignore_errors=True)  # the files alone first
            row = {"runs": size, "where": "local"}
            row.update(measure(str(local), env, size <= args.skip_report_above))
            rows.append(row)
            print(json.dumps(row), flush=True)
            shutil.rmtree(local / COMPACT)  # compacted on S3 itself: its stamps are the objects'
            if server is not None:
                uri = f"s3://scale/store-{size}"
                upload(local, uri, s3_env)
                row = {"runs": size, "where": "s3 (moto, loopback)"}
                row.update(measure(uri, s3_env, size <= args.skip_report_above))
                rows.append(row)
                print(json.dumps(row), flush=True)
    finally:
        if server is not None:
            os.killpg(server.pid, 15)
            server.wait(timeout=30)
    print(
        "| runs | where | check | summary | report | compact | summary, compacted "
        "| report, compacted | pyarrow.dataset (3 tables) |\n|---|---|---|---|---|---|---|---|---|"
    )
    for row in rows:
        cells = " | ".join(_cell(row, name) for name in COMMANDS)
        print(f"| {row['runs']:,} | {row['where']} | {cells} | {row['floor_s']:.1f} s |")
    print(
        json.dumps(
            {
                "rows": rows,
                "cpu": cpu_description(),
                "cpus": os.cpu_count(),
            }
        )
    )


if __name__ == "__main__":
    main()
