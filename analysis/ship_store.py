"""Copy a result store into the repository's ``data/``: its three tables, without the models.

    python analysis/ship_store.py SRC DST

The ``runs``, ``curves`` and ``episodes`` files and the format marker are copied; the runs'
artefacts (models, policies) and Ray Tune's state stay behind, and each ``runs`` row's
``artifacts`` and ``artifacts_sha256`` columns are cleared (a sealed row is sealed again) so that
``mbtrpo check DST`` finds nothing missing. Only finished
(``ok``) runs are copied, with their curves and episodes. DST is replaced.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from mbtrpo.results.schema import MARKER_FILE, ROWS_DIGEST_KEY, TABLES, rows_digest
from mbtrpo.results.store import atomic_write_table


def ship(source: Path, target: Path) -> int:
    """Copy the finished runs of ``source`` into ``target``; returns how many runs."""
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    shutil.copy2(source / MARKER_FILE, target / MARKER_FILE)
    finished = set()
    for path in sorted((source / "runs").rglob("*.parquet")):
        table = pq.read_table(path, partitioning=None)
        if table.column("status").to_pylist() != ["ok"]:
            continue
        for column in ("artifacts", "artifacts_sha256"):  # no models shipped, none listed
            index = table.schema.get_field_index(column)
            if index >= 0:
                empty = pa.nulls(len(table), table.schema.field(index).type)
                table = table.set_column(index, table.schema.field(index), empty)
        metadata = table.schema.metadata or {}
        if ROWS_DIGEST_KEY in metadata:  # a sealed row: sealed again, as it is now
            digest = rows_digest(table).encode()
            table = table.replace_schema_metadata({**metadata, ROWS_DIGEST_KEY: digest})
        atomic_write_table(table, target / path.relative_to(source))
        finished.add(path.stem)
    for name in TABLES[1:]:
        for path in sorted((source / name).rglob("*.parquet")):
            if path.stem in finished:
                destination = target / path.relative_to(source)
                destination.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, destination)
    return len(finished)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    print(f"{ship(Path(sys.argv[1]), Path(sys.argv[2]))} runs shipped to {sys.argv[2]}")
