"""A result store that checks itself: ``mbtrpo check DIR [--repair]``, and the check that
``summary``, ``report``, ``run`` and ``sweep`` make before they read.

What a sound store holds (see :mod:`mbtrpo.results.store`): under ``runs/``, ``curves/`` and
``episodes/`` only ``task=T/method=M/<run id>.parquet`` files, each readable (page checksums
verified), with its table's columns of schema version 1 (those added since may be absent, no
column of another name, each of its exact type) and only rows of the run its name says, each
once; one file per run id and table; for every ``ok`` run its curves and episodes files; and a
runs row whose configuration names the task and method of the partition it lies in, the row's
seed and experiment, and gives the row's run id (:meth:`ExperimentConfig.run_id` hashes the
settings: an edited setting is found in rows written before the seals too). Where the
runs row seals its files (``curves_sha256``, ...; rows written before the seals have none) each
file's size and SHA-256 must be those recorded, and the runs file's values must have the SHA-256
its metadata records: a changed byte is found even where the Parquet still parses. Anything else
is a *damage*: counting it would give wrong numbers, so the commands refuse the store and name
each damaged file on a line. A symbolic link anywhere in the store is damage too, and is never
followed: a store must not make its reader (or ``--repair``) touch files elsewhere.

An ``ok`` run whose ``artifacts`` column names a folder must have it, with the files its method
writes (:mod:`mbtrpo.run.artifacts`), the files its ``artifacts_sha256`` lists and, for ``mbtrpo
check``, their sizes and SHA-256 (the check before a table is read skips hashing the artefacts:
:func:`mbtrpo.run.artifacts.load_run` hashes them before loading). A run whose artefacts are gone is
damage of that run. Four things are *leftovers*, not damage, because an interrupted (or still
running) run leaves them, or because every documented reader skips them: hidden ``.tmp`` files
of an unfinished write (pyarrow and DuckDB globs over ``*.parquet`` skip them), hidden artefact
folders of an unfinished write, curves or episodes files of a run without a ``runs`` row (the
``runs`` row is the commit record: join on it, as the commands do), and stray files that are
not ``*.parquet`` (a ``.DS_Store``, notes) beside the tables' files.

``--repair`` moves every damaged file and leftover into ``_quarantine/<time>/`` under the store,
keeping its relative path: nothing is deleted, and nothing outside the store is moved (a
symbolic link is moved as the link). A run whose files were moved is no longer finished, so
``sweep --resume`` or ``run`` runs it again.

On object storage (``s3://...``) the same checks run over the listed keys. There are no
temporary files (each object is uploaded once, whole), but an artefact folder may be left half
uploaded by a killed run: an artefact folder whose run has no ``runs`` row is a leftover there.
``--repair`` moves by copying each object into ``_quarantine/`` and then deleting the original.

The shared teachers under ``teachers/`` are checked too (:mod:`mbtrpo.results.teacher_check`):
their places always, their files' contents by ``mbtrpo check`` (``artifact_hashes``).
"""

from __future__ import annotations

import os
import re
import stat
import sys
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from mbtrpo.results.artifact_check import artifact_leftovers, artifact_problems
from mbtrpo.results.checkpoint_check import checkpoint_problems
from mbtrpo.results.compact import (
    COMPACT,
    INDEX,
    Compact,
    CompactEntry,
    load_for_reading,
    max_index_bytes,
    relative,
)
from mbtrpo.results.compact_check import compact_problems
from mbtrpo.results.file_check import file_content
from mbtrpo.results.kept import KeptRows
from mbtrpo.results.links import links_inside
from mbtrpo.results.problems import (
    QUARANTINE,
    RUN_ID,
    FileContent,
    Problem,
    RunFile,
    link_problem,
)
from mbtrpo.results.schema import (
    ARTIFACTS,
    CHECKPOINTS,
    SEALED_TABLES,
    TABLES,
    TEACHERS,
    partition_file,
)
from mbtrpo.results.storage import Location, Stamp
from mbtrpo.results.teacher_check import teacher_problems
from mbtrpo.results.tune_seal import tune_state_problems

if TYPE_CHECKING:  # pandas only where a table is turned into a frame (not for `--help`)
    import pandas as pd
from mbtrpo.results.store import ResultsError, ResultStore

_PARTITION = re.compile(r"(task|method)=[\w.-]+")
"""A partition folder's name (a Hadoop marker such as ``task=x_$folder$`` is a stray, not one)."""


def _shape(root: Location, table: str, path: Location) -> RunFile | Problem:
    """The run a file belongs to by its place in the tree, or why it does not belong there."""
    parts = path.parts_below(root / table)
    if path.local is not None and path.local.is_symlink():
        return Problem(path, "a symbolic link, not a file of the store (never followed)", True)
    if path.name.startswith(".") and path.name.endswith(".tmp"):
        return Problem(path, "temporary file of an unfinished write", damage=False)
    if len(parts) < 3 and _PARTITION.fullmatch(path.name):
        # Not stray: the runs of that partition are hidden behind it (or would be written
        # into it and fail).
        return Problem(path, "a file in a partition folder's place", damage=True)
    if path.name.startswith((".", "_")) or not path.name.endswith(".parquet"):
        # Every reader of a table reads `*.parquet` files only, and skips hidden ones.
        return Problem(path, "a stray file, not of the store (readers skip it)", damage=False)
    expected = f"expected {table}/task=<task>/method=<method>/<run id>.parquet"
    if len(parts) != 3:
        return Problem(path, f"not a file of the store ({expected})", damage=True)
    task, method, name = parts
    run_id = name.removesuffix(".parquet")
    if not (task.startswith("task=") and method.startswith("method=") and RUN_ID.fullmatch(run_id)):
        return Problem(path, f"not a file of the store ({expected})", damage=True)
    return RunFile(table, task.removeprefix("task="), method.removeprefix("method="), run_id, path)


COMPACT_HINT = 3000
"""Files read one by one from which a reading command suggests ``mbtrpo compact``."""

READ_THREADS = 8
"""Files read at once: pyarrow and hashlib release the GIL while they read and hash, and on
object storage each file is a request whose latency the others overlap."""


Listed = tuple[RunFile, "Stamp | None", "CompactEntry | None", "FileContent | Problem"]
"""A table file in a run's place: its stamp, the compact's entry vouching for it (None: read
it), and what it holds."""


def _folders_in_file_places(directory: Location) -> list[Problem]:
    """Folders named as a run's file (``task=T/method=M/<run id>.parquet``), and entries in a
    partition that are neither files, folders nor links (a named pipe, a socket, a device),
    locally: a listing of files passes them by, and the run would read as one without that
    file (a pipe would hang its reader: it is never opened). No symbolic link is followed (a
    linked partition is named as a link elsewhere)."""
    if directory.local is None:  # object storage has no folders, only keys
        return []

    def entries(path: Path | str) -> list[os.DirEntry[str]]:
        try:
            with os.scandir(path) as found:
                return sorted(found, key=lambda e: e.name)
        except OSError:  # gone since, or unreadable: the listing of files names it
            return []

    def folders(path: Path | str) -> list[os.DirEntry[str]]:
        return [e for e in entries(path) if e.is_dir(follow_symlinks=False)]

    problems = []
    for task in folders(directory.local):
        if not task.name.startswith("task="):
            continue
        for method in folders(task.path):
            if not method.name.startswith("method="):
                continue
            for entry in entries(method.path):
                place = Location(local=Path(entry.path))
                if entry.is_dir(follow_symlinks=False):
                    if entry.name.endswith(".parquet"):
                        problems.append(Problem(place, "a folder in a run file's place", True))
                elif not entry.is_file(follow_symlinks=False) and not entry.is_symlink():
                    kind = _special_kind(entry)
                    problems.append(Problem(place, f"{kind}, not a file (never opened)", True))
    return problems


def _special_kind(entry: os.DirEntry[str]) -> str:
    """What a directory entry that is no file, folder or link is, in words."""
    mode = entry.stat(follow_symlinks=False).st_mode
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a device"


def _table_files(
    root: Location,
    table: str,
    listing: list[tuple[Location, Stamp | None]],
    compact: Compact | None,
    keep: bool,
) -> tuple[list[Listed], list[Problem]]:
    """One table's files in listing order, each read (its rows kept if ``keep``) unless the
    compact vouches for it; and the files that are not in a run's place."""
    placed: list[tuple[RunFile, Stamp | None, CompactEntry | None]] = []
    problems: list[Problem] = []
    for path, stamp in listing:
        shaped = _shape(root, table, path)
        if isinstance(shaped, Problem):
            problems.append(shaped)
            continue
        entry = None if compact is None else compact.covering(shaped, relative(root, path), stamp)
        placed.append((shaped, stamp, entry))
    unread = [shaped for shaped, _, entry in placed if entry is None]
    with ThreadPoolExecutor(min(READ_THREADS, max(1, len(unread)))) as pool:
        fresh = iter(list(pool.map(file_content, unread, [keep] * len(unread))))
    listed: list[Listed] = [
        (shaped, stamp, entry, entry.content() if entry is not None else next(fresh))
        for shaped, stamp, entry in placed
    ]
    return listed, problems


RunKey = tuple[str, str, str]
"""A run's task, method and run id."""


@dataclass
class _Reading:
    """What the check's first pass read of the tables' run files."""

    problems: list[Problem] = field(default_factory=list)
    files: dict[str, dict[str, list[RunFile]]] = field(
        default_factory=lambda: {table: defaultdict(list) for table in TABLES}
    )
    contents: dict[Location, FileContent] = field(default_factory=dict)
    runs: dict[RunKey, tuple[RunFile, FileContent]] = field(default_factory=dict)
    placed: dict[str, set[RunKey]] = field(default_factory=lambda: {t: set() for t in TABLES})
    """Files in a run's place, readable or not (a damaged one is named once, not also missing)."""
    read: dict[str, tuple[Stamp | None, tuple[int, str]]] = field(default_factory=dict)
    """Each readable file's path below the store, stamp and own digest (for the compact's
    check)."""
    unread_files: int = 0


def check_store(
    root: str | Path | Location,
    artifact_hashes: bool = True,
    tables: KeptRows | None = None,
    use_compact: bool = False,
) -> list[Problem]:
    """Every damaged file and leftover of the store at ``root`` (empty: the store is sound).

    ``artifact_hashes``: also hash every artefact against its runs row (``mbtrpo check`` does;
    the check before a table is read skips it: reading tables opens no artefact). ``tables``:
    filled with every readable run file's rows, by table, as the check read them (each file is
    read once, :data:`READ_THREADS` at a time). ``use_compact``: take each file the store's
    compact vouches for (same path and stamp) from it instead of reading it
    (:mod:`mbtrpo.results.compact`); without it every file is read, and the compact itself is
    checked against what was read.

    In passes: links in the top folders' places, the tables' files read, each run's files
    against its runs row, rows without a runs row, then the folders beside the tables."""
    root = Location.of(root)
    problems: list[Problem] = []
    for name in (*TABLES, ARTIFACTS, CHECKPOINTS, TEACHERS, QUARANTINE, COMPACT):
        link = link_problem(root, root / name)
        if link is not None:
            problems.append(link)
    linked = {p.path.name for p in problems}
    listings = {  # listed first: the compact's index may be no larger than they allow
        table: (root / table).stamped_files()
        for table in TABLES
        if table not in linked and (root / table).is_dir()
    }
    index_limit = max_index_bytes(sum(len(listing) for listing in listings.values()))
    compact = None
    if use_compact and COMPACT not in linked:
        compact = load_for_reading(root, with_rows=tables is not None, limit=index_limit)
    # `mbtrpo check` compares every compacted row with its file's: it keeps them to do so.
    compare = not use_compact and COMPACT not in linked and (root / COMPACT / INDEX).exists()
    keep = tables if tables is not None else (KeptRows() if compare else None)
    reading = _read_tables(root, linked, listings, compact, keep)
    problems += reading.problems
    problems += _run_problems(root, reading, ARTIFACTS not in linked, artifact_hashes)
    runs = reading.runs
    if ARTIFACTS not in linked:
        problems += artifact_leftovers(root, {run_id for (_, _, run_id) in runs})
    if not use_compact and COMPACT not in linked:
        problems += compact_problems(root, reading.read, keep, index_limit)
    if use_compact and reading.unread_files >= COMPACT_HINT:
        print(
            f"note: {reading.unread_files} files of {root} read one by one; `mbtrpo compact "
            f"{root}` lets later reads take those unchanged from one file per table",
            file=sys.stderr,
        )
    if CHECKPOINTS not in linked:
        finished = {key[2] for key, (_, content) in runs.items() if content.status == "ok"}
        problems += checkpoint_problems(root, finished, read=artifact_hashes)
    if TEACHERS not in linked:  # the shared teachers' files are read by `mbtrpo check` only
        problems += teacher_problems(root, read=artifact_hashes)
    if artifact_hashes:  # `mbtrpo check`: Ray Tune's pickles only where this key sealed them
        problems += tune_state_problems(root)
    named = {problem.path for problem in problems}
    problems += [  # every other link inside the store (a linked checkpoint folder, ...)
        Problem(link, "a symbolic link inside the store (never followed)", damage=True)
        for link in links_inside(root)
        if link not in named
    ]
    return problems


def _read_tables(
    root: Location,
    linked: set[str],
    listings: dict[str, list[tuple[Location, Stamp | None]]],
    compact: Compact | None,
    keep: KeptRows | None,
) -> _Reading:
    """The first pass: every table's run files read (or taken from ``compact``), their rows
    kept in ``keep``, and what is damaged in their places."""
    reading = _Reading()
    problems = reading.problems
    for table in TABLES:
        directory = root / table
        if table not in linked and directory.is_file():  # every run's file of it is missing
            problems.append(Problem(directory, f"a file in the {table} table's place", True))
        if table in linked or not directory.is_dir():
            continue
        listing = listings.get(table, [])
        listed, shape_problems = _table_files(root, table, listing, compact, keep is not None)
        problems += shape_problems + _folders_in_file_places(directory)
        reading.unread_files += sum(entry is None for _, _, entry, _ in listed)
        for shaped, stamp, entry, content in listed:
            reading.placed[table].add((shaped.task, shaped.method, shaped.run_id))
            if isinstance(content, Problem):
                problems.append(content)
                continue
            if keep is not None and entry is not None and compact is not None:
                source = compact.rows[table]
                keep.add_compacted(shaped, entry.stamp, content, source, entry.first, entry.rows)
            elif keep is not None and content.table is not None:
                keep.add_file(shaped, stamp, content, content.table)
                content.table = None
            reading.read[relative(root, shaped.path)] = (stamp, content.sealed)
            reading.files[table][shaped.run_id].append(shaped)
            reading.contents[shaped.path] = content
            if table == "runs":
                reading.runs[(shaped.task, shaped.method, shaped.run_id)] = (shaped, content)
    for table in TABLES:
        for run_id, copies in reading.files[table].items():
            if len(copies) > 1:
                problems += [
                    Problem(c.path, f"run {run_id} has {len(copies)} {table} files", damage=True)
                    for c in copies[1:]
                ]
    return reading


def _run_problems(
    root: Location, reading: _Reading, artifacts: bool, artifact_hashes: bool
) -> list[Problem]:
    """The second pass: each run's files against its runs row (missing, empty or not as sealed
    files; its artefacts, when ``artifacts`` are not behind a link), then the rows of runs
    without a runs row (an interrupted run's)."""
    problems: list[Problem] = []
    for key, (run_file, content) in sorted(reading.runs.items(), key=lambda item: item[0]):
        task, method, run_id = key
        missing = [t for t in SEALED_TABLES if key not in reading.placed[t]]
        if content.status == "ok" and missing:
            problems.append(
                Problem(run_file.path, f"run {run_id} is ok but its {' and '.join(missing)} "
                        "files are missing", damage=True)
            )  # fmt: skip
        curves = root / partition_file("curves", task, method, run_id)
        written_curves = reading.contents.get(curves)
        if content.records_curves and written_curves is not None and written_curves.rows == 0:
            # A finished run of its settings records curve points (teacher epochs, learner
            # evaluations): none is a truncated write or an edit, and its run would be
            # averaged without its numbers.
            problems.append(Problem(curves, "no rows, though its run is ok", damage=True))
        for table, seal in content.seals.items():
            sealed = root / partition_file(table, task, method, run_id)
            written = reading.contents.get(sealed)
            if written is not None and written.sealed != seal:
                what = "not as written: its size or SHA-256 is not what its runs row recorded"
                problems.append(Problem(sealed, what, damage=True))
        if content.status == "ok" and content.folder is not None and artifacts:
            problems += artifact_problems(root, run_file, content, artifact_hashes)
    for table in SEALED_TABLES:
        for copies in reading.files[table].values():
            for f in copies:
                if (f.task, f.method, f.run_id) not in reading.runs:
                    problems.append(
                        Problem(f.path, "no runs row: rows of an interrupted run", damage=False)
                    )
    return problems


def verify_store(root: str | Path | Location) -> None:
    """Raise :class:`ResultsError` naming each damaged file on a line (leftovers are fine).

    The artefacts' contents are not hashed here (their reader,
    :func:`mbtrpo.run.artifacts.load_run`, does before loading them, and ``mbtrpo check`` does)."""
    refuse_damage(root, check_store(root, artifact_hashes=False, use_compact=True))


def open_for_writing(out: str | Path | Location, absolute: bool = False) -> ResultStore:
    """The store at ``out`` (a local path or an object-storage URI) opened for a run's writes
    (made if new) and checked first: :class:`ResultsError` for an unusable place, or naming
    each damaged file on a line. ``absolute``: a local path is resolved first (a sweep's
    workers and Tune's trials run in other folders)."""
    location = Location.of(out)
    store = ResultStore.open(
        location if location.remote or not absolute else location.path.resolve()
    )
    verify_store(store.root)
    return store


def refuse_damage(root: str | Path | Location, problems: list[Problem]) -> None:
    damaged = [p for p in problems if p.damage]
    if not damaged:
        return
    lines = [f"damaged results: {p.line()}" for p in damaged]
    lines[-1] += f" (`mbtrpo check {root} --repair` moves damaged files aside)"
    raise ResultsError("\n".join(lines))


def read_verified(root: str | Path | Location) -> dict[str, pd.DataFrame]:
    """The store's three tables, as :func:`mbtrpo.results.store.read_table` reads them, from the
    very bytes :func:`verify_store`'s check read and verified (one read of each file, not two;
    files the store's compact vouches for taken from it), or :class:`ResultsError` naming each
    damaged file on a line."""
    kept = KeptRows()
    refuse_damage(root, check_store(root, artifact_hashes=False, tables=kept, use_compact=True))
    return {table: kept.frame(table) for table in TABLES}
