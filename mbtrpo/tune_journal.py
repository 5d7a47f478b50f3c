"""The Optuna study of ``mbtrpo tune``: its journal file, and a copy of it on object storage.

Optuna's ``JournalFileBackend`` appends to one file under a lock, which object storage has
neither of (no append, no lock). The searcher runs in the driver only, so the journal can
live on the driver's disk: for a local (or shared-mount) ``--out`` it is ``OUT/optuna.journal``
itself; for an object-storage ``--out`` it is a working copy in this machine's temporary
folder, and the store holds a mirror, ``OUT/optuna.journal``, uploaded whole (one PUT, which
replaces the object at once) whenever a trial starts, ends or fails, and at the end.

A search started again (``--resume``, or another search name in the same store, which shares
the journal) begins from the mirror, unless the working copy here is the same journal taken
further (the mirror is a prefix of it: the journal only ever grows), as after a driver that
died between two uploads.
"""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path
from typing import Any

from ray.tune import Callback

from mbtrpo.storage import Location

JOURNAL_NAME = "optuna.journal"


def journal_path(root: Location) -> Path:
    """Where the driver's journal lives for the store at ``root``: in the store itself when
    it is a local folder; for object storage a working copy in the temporary folder (one per
    store URI, so that the searcher state Tune saves finds it again on resume)."""
    if not root.remote:
        return root.path / JOURNAL_NAME
    digest = hashlib.sha256(str(root).encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / "mbtrpo-tune" / digest / JOURNAL_NAME


def fetch_journal(root: Location) -> Path:
    """Prepare the driver's journal for the store at ``root``; returns its path.

    Local store: nothing to do. Object storage: the working copy is made the mirror's content
    (empty if the store has none), unless it already extends the mirror.
    """
    local = journal_path(root)
    if not root.remote:
        return local
    mirror = root / JOURNAL_NAME
    stored = mirror.read_bytes() if mirror.is_file() else b""
    local.parent.mkdir(parents=True, exist_ok=True)
    if local.is_file() and local.read_bytes().startswith(stored) and stored:
        return local  # this machine's copy is the same study, taken further
    local.write_bytes(stored)
    return local


def mirror_journal(root: Location) -> None:
    """Upload the working copy to ``OUT/optuna.journal`` (object storage only), whole."""
    if root.remote:
        local = journal_path(root)
        if local.is_file():
            (root / JOURNAL_NAME).write_bytes(local.read_bytes())


class MirrorJournal(Callback):
    """A Tune callback that mirrors the journal on every trial's start, end and failure (the
    searcher, in the driver, has written its ask or tell by then). A class of this module,
    not a closure: Tune pickles its callbacks with the search's state."""

    def __init__(self, root: Location) -> None:
        self.root = root

    def on_trial_start(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        mirror_journal(self.root)

    def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        mirror_journal(self.root)

    def on_trial_error(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        mirror_journal(self.root)
