"""A store's compacted tables: ``mbtrpo compact STORE``, and how the readers use them.

Every command reads a store through its check (:func:`mbtrpo.results.check.read_verified`),
which opens, parses and hashes every run file: three per run, so at ten thousand runs the
Parquet parsing alone takes about a minute on two cores, and on object storage each file is a
request. ``mbtrpo compact STORE`` checks the whole store once, refuses it if it is damaged, and
writes what the check read into ``STORE/_compact/``:

- ``runs-<sha>.parquet``, ``curves-<sha>.parquet``, ``episodes-<sha>.parquet``: every readable
  file's rows of each table, in the reader's frame schema (:mod:`mbtrpo.results.kept`), in
  the order the files were listed;
- ``index.json``, written last: the compacted files' sizes and SHA-256, and for every run file
  covered its path in the store, its :data:`~mbtrpo.results.storage.Stamp` (size, modified and
  changed times as the listing gave them before it was read), its own size and SHA-256, where its
  rows are in the compacted table, and (runs files) what the store-wide checks need of its row.

The per-run files stay the source of truth. A reader lists the store as before (one listing);
a file whose path and stamp are the index's is the file compacted, and its rows and facts come
from the compacted tables; any other file (new since, rewritten by ``--force``, touched) is read
and checked as without a compact, and the compacted rows of files gone are not read. Every
store-wide check (missing files, a run's seals against its files, copies, artefacts) runs over
both alike. The compacted tables are checked against the index's SHA-256 before use; a damaged
or unreadable compact is set aside with one line on stderr, and the store is read whole.

``mbtrpo check`` reads every file, as ever, and names a compact that is damaged, or that covers
a file which has changed or gone, as a leftover (``--repair`` moves it aside; ``mbtrpo compact``
writes it again). ``_compact`` begins with an underscore, which every Parquet dataset reader
(pyarrow, DuckDB's hive globs, Spark) skips.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from mbtrpo.errors import error_line
from mbtrpo.results.kept import KeptRows, frame_schema
from mbtrpo.results.problems import FileContent, Problem, RunFile
from mbtrpo.results.schema import TABLES, file_digest
from mbtrpo.results.storage import Location, Stamp

COMPACT = "_compact"
"""The folder of a store's compacted tables."""
INDEX = "index.json"
FORMAT = "mbtrpo-compact"
VERSION = 1


class CompactError(Exception):
    """A compact that cannot be used: unreadable, of another format, or not as written."""


@dataclass(frozen=True)
class CompactEntry:
    """One run file as compacted."""

    stamp: Stamp
    sealed: tuple[int, str]
    """The file's own size and SHA-256."""
    first: int
    """Index of its first row in its table's compacted rows."""
    rows: int
    facts: dict[str, Any]
    """runs: the row's ``status``, ``folder``, ``manifest`` and ``seals`` (see FileContent)."""

    def content(self) -> FileContent:
        """What the check would have found in the file (its rows aside)."""
        seals = {
            table: (None if size is None else int(size), str(digest))
            for table, (size, digest) in self.facts.get("seals", {}).items()
        }
        return FileContent(
            sealed=self.sealed,
            status=str(self.facts.get("status", "")),
            folder=self.facts.get("folder"),
            manifest=self.facts.get("manifest"),
            seals=seals,
        )


@dataclass
class Compact:
    """A store's compact, as its index says (and its rows, when loaded with them)."""

    folder: Location
    entries: dict[str, dict[str, CompactEntry]]
    """Per table, each covered file's path relative to the store, and its entry."""
    rows: dict[str, pa.Table]
    """Per table, the compacted rows (empty when loaded without them)."""

    def covering(self, file: RunFile, relative: str, stamp: Stamp | None) -> CompactEntry | None:
        """The entry that vouches for ``file`` as listed now, if the compact has one."""
        entry = self.entries[file.table].get(relative)
        if entry is None or stamp is None or entry.stamp != stamp:
            return None
        if self.rows and file.table not in self.rows:
            return None
        return entry


def relative(root: Location, path: Location) -> str:
    """A file's path below the store, with ``/`` (as the index names it)."""
    return "/".join(path.parts_below(root))


def load_compact(root: Location, with_rows: bool) -> Compact | None:
    """The compact of the store at ``root`` (None: it has none); :class:`CompactError` when
    it is damaged. ``with_rows``: also read the compacted tables, each checked against the
    index's size and SHA-256 and against its frame schema."""
    folder = root / COMPACT
    index_file = folder / INDEX
    if not index_file.is_file():
        return None
    try:
        index = json.loads(index_file.read_bytes())
        if index.get("format") != FORMAT or index.get("version") != VERSION:
            raise CompactError(f"{INDEX} is not of format {FORMAT} version {VERSION}")
        entries = {table: _entries(index["files"][table]) for table in TABLES}
        rows = {}
        if with_rows:
            for table in TABLES:
                rows[table] = _rows(folder, table, index["tables"][table])
    except CompactError:
        raise
    except Exception as error:  # a damaged index: any failure to parse it
        raise CompactError(f"{INDEX} unreadable ({error_line(error, limit=100)})") from None
    return Compact(folder, entries, rows)


def _entries(listed: list[list[Any]]) -> dict[str, CompactEntry]:
    entries = {}
    for path, size, modified, changed, sealed_size, sealed_sha, first, rows, facts in listed:
        stamp = (int(size), int(modified), int(changed))
        entries[str(path)] = CompactEntry(
            stamp, (int(sealed_size), str(sealed_sha)), int(first), int(rows), dict(facts)
        )
    return entries


def _rows(folder: Location, table: str, described: dict[str, Any]) -> pa.Table:
    name = str(described["file"])
    if "/" in name or not name.startswith(f"{table}-"):
        raise CompactError(f"{INDEX} names {name[:60]!r} for {table}")
    data = (folder / name).read_bytes()
    if file_digest(data) != (described["bytes"], described["sha256"]):
        raise CompactError(f"{name} is not as written (its size or SHA-256 differs)")
    rows = pq.read_table(pa.BufferReader(data))
    if rows.schema.remove_metadata() != frame_schema(table):
        raise CompactError(f"{name} is not of the {table} schema")
    return rows


def load_for_reading(root: Location, with_rows: bool) -> Compact | None:
    """:func:`load_compact` for a command that reads: a damaged compact is named on one line
    of stderr and not used (the store is then read whole, as without one)."""
    try:
        return load_compact(root, with_rows)
    except CompactError as error:
        print(
            f"warning: {root / COMPACT}: {error}; reading every file instead "
            f"(`mbtrpo compact {root}` writes it again)",
            file=sys.stderr,
        )
        return None


def write_compact(root: Location, kept: KeptRows) -> tuple[int, int]:
    """Write ``kept`` (a whole check's reading of a sound store) as the store's compact;
    returns ``(files covered, bytes written)``. The tables go under new names and the index
    last, so that a reader sees the old compact or the new one, never a mix; the old tables
    are deleted after."""
    folder = root / COMPACT
    before = folder.files() if folder.is_dir() else []
    described: dict[str, dict[str, Any]] = {}
    files: dict[str, list[list[Any]]] = {}
    written = 0
    new: list[Location] = []
    try:
        for table in TABLES:
            sink = pa.BufferOutputStream()
            pq.write_table(kept.table(table), sink, compression="zstd")
            data = sink.getvalue().to_pybytes()
            size, digest = file_digest(data)
            name = f"{table}-{digest[:16]}.parquet"
            new.append(folder / name)
            new[-1].write_bytes(data)
            written += size
            described[table] = {"file": name, "bytes": size, "sha256": digest}
    except BaseException:  # nothing half-written left behind: the old compact stays whole
        for location in new:
            if location not in before:
                location.delete()
        raise
    for table in TABLES:
        files[table] = [
            [
                relative(root, item.file.path),
                *item.stamp,
                *item.content.sealed,
                item.first,
                item.rows,
                _facts(item.content) if table == "runs" else {},
            ]
            for item in kept.files[table]
            if item.stamp is not None
        ]
    index = {
        "format": FORMAT,
        "version": VERSION,
        "written_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "tables": described,
        "files": files,
    }
    data = json.dumps(index, separators=(",", ":")).encode()
    (folder / INDEX).write_bytes(data)
    kept_names = {entry["file"] for entry in described.values()} | {INDEX}
    for old in before:
        if old.name not in kept_names:
            old.delete()
    return sum(len(listed) for listed in files.values()), written + len(data)


def _facts(content: FileContent) -> dict[str, Any]:
    return {
        "status": content.status,
        "folder": content.folder,
        "manifest": content.manifest,
        "seals": {table: list(seal) for table, seal in content.seals.items()},
    }


def compact_problems(
    root: Location, read: dict[str, tuple[Stamp | None, tuple[int, str]]]
) -> list[Problem]:
    """``mbtrpo check``'s word on the compact, from a reading of every file (``read``: each
    readable run file's path below the store, stamp and own size and SHA-256): a leftover when
    it is damaged, or covers a file that has changed or gone since it was written."""
    folder = root / COMPACT
    if not folder.exists():
        return []
    try:
        compact = load_compact(root, with_rows=True)
    except CompactError as error:
        return [Problem(folder, f"a damaged compact ({error}); `mbtrpo compact` writes it "
                        "again", damage=False)]  # fmt: skip
    if compact is None:
        return [Problem(folder, f"a compact without its {INDEX} (an unfinished write)", False)]
    changed = sum(
        read.get(path) != (entry.stamp, entry.sealed)
        for entries in compact.entries.values()
        for path, entry in entries.items()
    )
    if not changed:
        return []
    what = f"a stale compact: {changed} of the files it covers changed or gone since it was "
    return [Problem(folder, what + "written (`mbtrpo compact` writes it again)", damage=False)]
