"""Copy a result store into the repository's ``data/``: its three tables, without the models.

    python analysis/ship_store.py SRC DST [--keep-artifacts RUN_ID ...] [--also STORE:METHOD,...]

The ``runs``, ``curves`` and ``episodes`` files and the format marker are copied; the runs'
artefacts (models, policies) and Ray Tune's state stay behind, and each ``runs`` row's
``artifacts`` and ``artifacts_sha256`` columns are cleared (a sealed row is sealed again) so that
``mbtrpo check DST`` finds nothing missing. ``--keep-artifacts RUN_ID`` keeps one run's
artefacts and its row as it is, so that ``mbtrpo evaluate`` and ``mbtrpo render`` work on it
from a clone (``.gitignore`` leaves ``data/*/artifacts/`` out: add them with ``git add -f``).
Only finished (``ok``) runs are copied, with their curves and episodes. DST is replaced.
``--also STORE:METHOD[,METHOD...]`` adds the finished runs of those methods from another store
(without artefacts; a run id SRC has too is taken from SRC), e.g. the Table I planners' runs,
which no learner evaluation touches, beside the learners of a newer store.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from mbtrpo.results.schema import (
    MARKER_FILE,
    ROWS_DIGEST_KEY,
    TABLES,
    artifacts_folder,
    rows_digest,
)
from mbtrpo.results.store import atomic_write_table


class ShipError(Exception):
    """What makes a store unshippable as asked; raised before anything is written."""


def finished_runs(source: Path) -> dict[str, tuple[str, str, Path]]:
    """Run id -> (task, method, its ``runs`` file) of every finished run of ``source``."""
    finished = {}
    for path in sorted((source / "runs").rglob("*.parquet")):
        parts = path.relative_to(source / "runs").parts
        if len(parts) != 3 or not (parts[0].startswith("task=") and parts[1].startswith("method=")):
            raise ShipError(f"{path}: not a runs file of a store (runs/task=T/method=M/ID.parquet)")
        if pq.read_table(path, partitioning=None).column("status").to_pylist() == ["ok"]:
            finished[path.stem] = (
                parts[0].removeprefix("task="),
                parts[1].removeprefix("method="),
                path,
            )
    return finished


def _marker(store: Path) -> object:
    """The store's format marker, parsed; a folder without one is no store."""
    try:
        return json.loads((store / MARKER_FILE).read_text())
    except (OSError, ValueError, RecursionError):
        raise ShipError(f"{store}: not a result store (no readable {MARKER_FILE})") from None


def ship(
    source: Path,
    target: Path,
    keep_artifacts: frozenset[str] = frozenset(),
    also: Sequence[tuple[Path, frozenset[str]]] = (),
) -> int:
    """Copy the finished runs of ``source`` into ``target``; returns how many runs. The runs in
    ``keep_artifacts`` (run ids) keep their artefacts; each must be a finished run of
    ``source`` with its artefact folder. ``also``: (store, methods) whose finished runs of
    those methods join, unless ``source`` has the same run id. Every refusal is a
    :class:`ShipError`, raised before anything is written."""
    finished = finished_runs(source)
    for run_id in sorted(keep_artifacts):
        if run_id not in finished:
            raise ShipError(f"--keep-artifacts {run_id}: not a finished run of {source}")
        task, method, _ = finished[run_id]
        if not (source / artifacts_folder(task, method, run_id)).is_dir():
            raise ShipError(f"--keep-artifacts {run_id}: {source} holds no artefacts of it")
    # Run id -> the store its files are copied from (and its task, method and runs file).
    chosen = {run_id: (source, *where) for run_id, where in finished.items()}
    marker = _marker(source)
    for store, methods in also:
        if _marker(store) != marker:
            raise ShipError(
                f"--also {store}: its format marker differs from {source}'s "
                "(run mbtrpo check --upgrade on both first)"
            )
        runs = {i: w for i, w in finished_runs(store).items() if w[1] in methods}
        if not runs:
            raise ShipError(f"--also {store}: no finished run of {', '.join(sorted(methods))}")
        for run_id, where in runs.items():
            chosen.setdefault(run_id, (store, *where))
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    shutil.copy2(source / MARKER_FILE, target / MARKER_FILE)
    for run_id, (store, task, method, path) in chosen.items():
        row = target / path.relative_to(store)
        if run_id in keep_artifacts:  # the row as written: it lists what is copied
            folder = artifacts_folder(task, method, run_id)
            shutil.copytree(source / folder, target / folder)
            row.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, row)
            continue
        table = pq.read_table(path, partitioning=None)
        for column in ("artifacts", "artifacts_sha256"):  # no models shipped, none listed
            index = table.schema.get_field_index(column)
            if index >= 0:
                empty = pa.nulls(len(table), table.schema.field(index).type)
                table = table.set_column(index, table.schema.field(index), empty)
        metadata = table.schema.metadata or {}
        if ROWS_DIGEST_KEY in metadata:  # a sealed row: sealed again, as it is now
            digest = rows_digest(table).encode()
            table = table.replace_schema_metadata({**metadata, ROWS_DIGEST_KEY: digest})
        atomic_write_table(table, row)
    for store in dict.fromkeys(where[0] for where in chosen.values()):
        for name in TABLES[1:]:
            for path in sorted((store / name).rglob("*.parquet")):
                if path.stem in chosen and chosen[path.stem][0] == store:
                    destination = target / path.relative_to(store)
                    destination.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(path, destination)
    return len(chosen)


def _also(text: str) -> tuple[Path, frozenset[str]]:
    """``STORE:METHOD[,METHOD...]`` -> (store, methods); argparse shows a ValueError's type."""
    store, separator, methods = text.rpartition(":")
    names = frozenset(m for m in methods.split(",") if m)
    if not separator or not store or not names:
        raise argparse.ArgumentTypeError(f"{text!r}: expected STORE:METHOD[,METHOD...]")
    return Path(store), names


def main(argv: list[str]) -> int:
    """The command line: ``SRC DST [--keep-artifacts RUN_ID ...]``; exit 2 on a refusal."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("source", type=Path, help="the result store to ship")
    parser.add_argument("target", type=Path, help="the folder under data/ (replaced)")
    parser.add_argument(
        "--keep-artifacts",
        action="append",
        default=[],
        metavar="RUN_ID",
        help="ship this run's artefacts too (repeatable)",
    )
    parser.add_argument(
        "--also",
        action="append",
        default=[],
        type=_also,
        metavar="STORE:METHOD,...",
        help="add another store's finished runs of these methods (repeatable)",
    )
    args = parser.parse_args(argv)
    try:
        count = ship(args.source, args.target, frozenset(args.keep_artifacts), args.also)
    except ShipError as error:
        print(f"ship_store: {error}", file=sys.stderr)
        return 2
    print(f"{count} runs shipped to {args.target}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
