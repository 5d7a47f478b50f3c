"""What a store's check read, kept for the reader: each table's rows, file by file, in the
order the files were listed (:func:`mbtrpo.results.check.check_store` fills it).

A file's rows come either from the file itself, read and checked, or from the store's compacted
tables (:mod:`mbtrpo.results.compact`) when its stamp says it is the file compacted. Either way
they are in the table's *frame schema*: every column of the table (those a file predates as
nulls) and the partition columns ``task`` and ``method``, as
:func:`mbtrpo.results.store.read_table` reads them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import pyarrow as pa

from mbtrpo.results.problems import FileContent, RunFile
from mbtrpo.results.schema import PARTITION_SCHEMA, SCHEMAS, TABLES
from mbtrpo.results.storage import Stamp

if TYPE_CHECKING:  # pandas only where a table is turned into a frame (not for `--help`)
    import pandas as pd


def frame_schema(table: str) -> pa.Schema:
    """A table's columns as a reader gets them: its full schema, then ``task`` and ``method``."""
    return pa.schema(list(SCHEMAS[table]) + list(PARTITION_SCHEMA))


def framed(file: RunFile, rows: pa.Table) -> pa.Table:
    """One file's rows in its table's frame schema (columns it predates as nulls)."""
    count, present = rows.num_rows, set(rows.column_names)
    columns = [
        rows.column(f.name) if f.name in present else pa.nulls(count, f.type)
        for f in SCHEMAS[file.table]
    ]
    columns += [pa.array([file.task] * count, pa.string())]
    columns += [pa.array([file.method] * count, pa.string())]
    return pa.Table.from_arrays(columns, schema=frame_schema(file.table))


@dataclass(frozen=True)
class KeptFile:
    """One readable table file as the check found it, and where its rows are in the kept rows."""

    file: RunFile
    stamp: Stamp | None
    """What the listing said of it before it was read (None: a symbolic link, or an object
    listed without a modification time; never taken from a compact)."""
    content: FileContent
    """What it holds that the store-wide checks need (its rows not kept here)."""
    first: int
    """Index of its first row in its table's kept rows."""
    rows: int


class KeptRows:
    """Per table, each readable file's rows in listing order, and what each file was.

    Consecutive files taken from one compacted table are kept as one slice of it, so that a
    store read wholly from its compacted tables costs one slice per table, not one per file.
    """

    def __init__(self) -> None:
        self.files: dict[str, list[KeptFile]] = {table: [] for table in TABLES}
        self._pieces: dict[str, list[pa.Table]] = {table: [] for table in TABLES}
        self._rows = dict.fromkeys(TABLES, 0)
        # The slice of a compacted table still growing: (that table, first row, rows).
        self._open: dict[str, tuple[pa.Table, int, int] | None] = dict.fromkeys(TABLES)

    def add_file(
        self, file: RunFile, stamp: Stamp | None, content: FileContent, rows: pa.Table
    ) -> None:
        """A file read and checked: its own rows."""
        self._close(file.table)
        self._pieces[file.table].append(framed(file, rows))
        self._note(file, stamp, content, rows.num_rows)

    def add_compacted(
        self,
        file: RunFile,
        stamp: Stamp,
        content: FileContent,
        source: pa.Table,
        first: int,
        rows: int,
    ) -> None:
        """A file taken from a compacted table: rows ``first:first + rows`` of ``source``."""
        open_slice = self._open[file.table]
        if open_slice is not None and open_slice[0] is source:
            _, start, count = open_slice
            if start + count == first:  # right after the slice: it grows
                self._open[file.table] = (source, start, count + rows)
                self._note(file, stamp, content, rows)
                return
        self._close(file.table)
        self._open[file.table] = (source, first, rows)
        self._note(file, stamp, content, rows)

    def table(self, table: str) -> pa.Table:
        """Every kept row of ``table``, in its frame schema."""
        self._close(table)
        pieces = self._pieces[table]
        if len(pieces) == 1:
            return pieces[0]
        return pa.concat_tables(pieces) if pieces else frame_schema(table).empty_table()

    def frame(self, table: str) -> pd.DataFrame:
        """:meth:`table` as pandas (pandas imported by pyarrow here)."""
        frame: pd.DataFrame = self.table(table).to_pandas()
        return frame

    def _note(self, file: RunFile, stamp: Stamp | None, content: FileContent, rows: int) -> None:
        first = self._rows[file.table]
        self.files[file.table].append(KeptFile(file, stamp, content, first, rows))
        self._rows[file.table] = first + rows

    def _close(self, table: str) -> None:
        open_slice = self._open[table]
        if open_slice is not None:
            source, first, rows = open_slice
            self._pieces[table].append(source.slice(first, rows))
            self._open[table] = None
