"""What one run file of a store holds, and what is wrong with it (:func:`file_content`).

A file is read whole (page checksums verified) and judged on its own: its table's columns of
their types, only rows of its own run, each once, and for a ``runs`` file its one row: a status,
the schema version, a configuration that mbtrpo reads, in the partition's task and method, with
the row's seed, experiment and run id (the id hashes the settings), times that are seconds, and
the seals of its curves and episodes files. What the whole store must hold besides (every run's
files, the seals matched, artefacts, leftovers) is :mod:`mbtrpo.results.check`'s.
"""

from __future__ import annotations

import json
import math

import pyarrow as pa
import pyarrow.parquet as pq

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.errors import error_line
from mbtrpo.results.problems import FileContent, Problem, RunFile, shown
from mbtrpo.results.schema import (
    FIRST_COLUMNS,
    ROWS_DIGEST_KEY,
    SCHEMA_VERSION,
    SCHEMAS,
    SEALED_TABLES,
    file_digest,
    rows_digest,
)

_KEY_COLUMNS = {
    "runs": {"run_id", "status", "config"},
    "curves": {"run_id", "stage", "step", "real_samples"},
    "episodes": {"run_id", "stage", "episode", "episode_return"},
}
"""Columns that tell the tables apart (a curves file in a runs file's place, say)."""
_ROW_KEYS = {"curves": ("stage", "step"), "episodes": ("stage", "episode")}
"""What names a row within a run's file: two rows with the same key are one row twice."""


def file_content(file: RunFile, keep: bool = False) -> FileContent | Problem:
    """What a run file holds (its rows too, if ``keep``), or the problem with its content."""
    try:
        data = file.path.read_bytes()
        table = pq.ParquetFile(pa.BufferReader(data), page_checksum_verification=True).read()
    except Exception as error:  # any failure to read it is damage of this file, never a
        # traceback (a column name that is not UTF-8 fails as UnicodeDecodeError)
        first = error_line(error, limit=120, typed=isinstance(error, UnicodeError))
        return Problem(file.path, f"unreadable Parquet ({first})", damage=True)
    problem = _columns_problem(file, table)
    if problem is None:
        problem = _rows_problem(file, table)
    if problem is not None:
        return Problem(file.path, problem, damage=True)
    content = FileContent(
        sealed=file_digest(data), table=table if keep else None, rows=table.num_rows
    )
    if file.table == "runs":
        problem = _runs_row_problem(file, table, content)
        if problem is not None:
            return Problem(file.path, problem, damage=True)
    return content


def _columns_problem(file: RunFile, table: pa.Table) -> str | None:
    """What is wrong with a file's columns: a file holds its table's columns of schema version
    1, each of its type; those added since may be absent (a file written before them), and a
    column of no schema is damage (a renamed column would otherwise read as null)."""
    names = table.column_names
    schema = SCHEMAS[file.table]
    if len(set(names)) != len(names):
        return "holds two columns of one name"
    if not _KEY_COLUMNS[file.table] <= set(names):
        owner = next((n for n, keys in _KEY_COLUMNS.items() if keys <= set(names)), None)
        found = f"{owner} columns" if owner else "foreign columns"
        return f"holds {found}, not {file.table} columns"
    unknown = [name for name in names if name not in schema.names]
    if unknown:
        names = ", ".join(shown(name) for name in unknown)
        return f"column {names} is not of the {file.table} schema (renamed? a newer mbtrpo's?)"
    missing = [name for name in FIRST_COLUMNS[file.table] if name not in names]
    if missing:
        return f"lacks the column {', '.join(missing)}"
    for name in names:
        found, wanted = table.schema.field(name).type, schema.field(name).type
        if found != wanted:  # exactly: a castable type (ms for us) would change the values
            return f"column {name} is of type {found}, not {wanted}"
    return None


def _rows_problem(file: RunFile, table: pa.Table) -> str | None:
    """What is wrong with a file's rows: only rows of its own run, each once."""
    ids = set(table.column("run_id").to_pylist())
    if ids - {file.run_id}:
        others = ", ".join(sorted(str(i) for i in ids - {file.run_id}))[:60]
        return f"holds rows of run {shown(others)}, not of {file.run_id} (a copy?)"
    keys = _ROW_KEYS.get(file.table)
    if keys is not None:
        rows = list(zip(*(table.column(key).to_pylist() for key in keys), strict=True))
        repeated = len(rows) - len(set(rows))
        if repeated:
            return f"{repeated} of its {len(rows)} rows repeat another's ({', '.join(keys)})"
    return None


def _config_problem(row: dict[str, object]) -> str | ExperimentConfig:
    """What is wrong with a runs row's configuration as mbtrpo reads it back, or the
    configuration: it must be one (a known method, its sections of their shapes), give the
    row's run id (the id is a hash of its settings: a value edited after the run was written
    changes it) and name the row's experiment (task and method are the partition's, checked
    against the config before)."""
    try:
        stored = ExperimentConfig.from_stored(str(row["config"]))
        stored.method_record  # noqa: B018 - an unknown method raises here
        run_id = stored.run_id()
    except (ValueError, TypeError, RecursionError) as error:
        return f"its config is not a configuration ({error_line(error, limit=120)})"
    if run_id != row["run_id"]:
        return f"its config gives run id {run_id}, not its own (edited after it was written?)"
    if row["experiment"] != stored.experiment:
        said = shown(str(row["experiment"]))
        return f"its experiment column is {said}, its config's {shown(stored.experiment)}"
    return stored


def _records_curve_points(config: ExperimentConfig) -> bool:
    """Whether a finished run of ``config`` has curve rows: a teacher's epochs, or a learner's
    evaluations (``learner.eval_every: 0`` is none; TRPO has no teacher)."""
    method = config.method_record
    if method.planner is not None and config.teacher.epochs > 0:
        return True
    return method.learner and config.learner.eval_every > 0


def _runs_row_problem(file: RunFile, table: pa.Table, content: FileContent) -> str | None:
    """What is wrong with a runs file's one row; fills ``content`` from it when nothing is."""
    if table.num_rows != 1:
        return f"{table.num_rows} runs rows; a run has one"
    row = table.to_pylist()[0]
    if row["status"] not in ("ok", "failed"):
        return f"status {shown(str(row['status']))!r} is neither ok nor failed"
    if row["schema_version"] != SCHEMA_VERSION:
        return f"schema_version {row['schema_version']}, not {SCHEMA_VERSION}"
    try:
        config = json.loads(str(row["config"]))
    except (ValueError, RecursionError):  # RecursionError: JSON nested past Python's stack
        config = None
    if not isinstance(config, dict):
        return "its config is not a JSON object"
    for key, place in (("task", file.task), ("method", file.method)):
        if config.get(key) != place:
            said = shown(str(config.get(key)))
            return f"its config has {key} {said}, but the file lies under {key}={place} (moved?)"
    if config.get("seed") != row["seed"]:
        return f"its config has seed {config.get('seed')}, its row seed {row['seed']}"
    stored = _config_problem(row)
    if isinstance(stored, str):
        return stored
    for column in ("wall_time_s", "cpu_time_s"):  # a finished run's times are seconds
        seconds = row.get(column)  # (a run that failed for good may have none: NaN)
        ok = row["status"] == "ok"
        if ok and seconds is not None and not (math.isfinite(seconds) and seconds >= 0):
            return f"its {column} is {seconds}, not a time"
    content.records_curves = row["status"] == "ok" and _records_curve_points(stored)
    seals = {
        name: (row.get(f"{name}_bytes"), row.get(f"{name}_sha256"))
        for name in SEALED_TABLES
        if row.get(f"{name}_sha256") is not None
    }
    recorded = (table.schema.metadata or {}).get(ROWS_DIGEST_KEY)
    if recorded is not None and recorded.decode(errors="replace") != rows_digest(table):
        return "its values are not the ones written (their SHA-256 differs)"
    if recorded is None and (seals or row.get("artifacts_sha256") is not None):
        return "lacks the SHA-256 of its values, which a runs row of its columns carries"
    content.status = str(row["status"])
    folder = row.get("artifacts")
    content.folder = None if folder is None else str(folder)
    content.manifest = row.get("artifacts_sha256")
    content.seals = {name: (size, str(digest)) for name, (size, digest) in seals.items()}
    return None
