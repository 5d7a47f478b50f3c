"""What a store's check reports and the shapes it passes around (:mod:`mbtrpo.results.check`).

:class:`Problem` is one damaged or left-over file; :class:`RunFile` a table file placed where a
run's file belongs; :class:`FileContent` what a readable one holds that the store-wide checks
need; :func:`link_problem` finds a symbolic link on the way into the store (never followed).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import pyarrow as pa

from mbtrpo.errors import printable
from mbtrpo.results.storage import Location

QUARANTINE = "_quarantine"
RUN_ID = re.compile(r"[0-9a-f]{16}")


@dataclass(frozen=True)
class Problem:
    """One file of a store that is damaged (``damage``) or left over by an interrupted run."""

    path: Location
    what: str
    damage: bool

    def line(self) -> str:
        return f"{self.path}: {self.what}"


@dataclass(frozen=True)
class RunFile:
    table: str
    task: str
    method: str
    run_id: str
    path: Location


@dataclass
class FileContent:
    """What a readable run file holds that the store-wide checks need."""

    sealed: tuple[int, str]
    """Its own size and SHA-256 (compared with the seal in its run's runs row)."""
    status: str = ""
    """runs: the row's status."""
    folder: str | None = None
    """runs: the ``artifacts`` column (None: no artefacts kept)."""
    manifest: str | None = None
    """runs: the ``artifacts_sha256`` column (None: written before it)."""
    seals: dict[str, tuple[int | None, str]] = field(default_factory=dict)
    """runs: ``{table: (bytes, sha256)}`` of the curves and episodes files it commits."""
    table: pa.Table | None = None
    """Its rows, when the check was asked to keep what it read (:func:`check_store`)."""
    rows: int | None = None
    """How many rows it holds (None: not known)."""
    records_curves: bool = False
    """runs: the run is ``ok`` and its settings record curve points (its curves file must
    hold some); False where not known (a file the compact vouches for)."""


def shown(name: str) -> str:
    """A name as a line may print it (control characters escaped), at most 60 characters."""
    return printable(name)[:60]


def link_problem(root: Location, path: Location) -> Problem | None:
    """A symbolic link at ``path`` or in a folder between ``root`` and it (locally)."""
    if root.local is None or path.local is None:
        return None
    parts = path.parts_below(root)
    for depth in range(1, len(parts) + 1):
        step = root.local.joinpath(*parts[:depth])
        if step.is_symlink():
            what = "a symbolic link, not a folder of the store (never followed)"
            return Problem(Location(local=step), what, damage=True)
    return None
