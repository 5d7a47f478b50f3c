"""The store's torch-saved files (a run's checkpoints, the shared teachers): written whole, read
back with plain values only, and the shared teacher's file as the store's check reads it.

    STORE/teachers/task=T/TEACHER_ID/teacher.pt

torch is imported only when a file is read or written: the check of a store's places, and a
sweep's driver, import this module without it.
"""

from __future__ import annotations

import io
from typing import Any

from mbtrpo.results.storage import Location

TEACHER_FORMAT = "mbtrpo-teacher-1"
TEACHER_FILE = "teacher.pt"
CHECKPOINT_FORMAT = "mbtrpo-checkpoint-1"
"""The ``format`` of a run's checkpoint (:mod:`mbtrpo.run.checkpoints`)."""


class UnfitFile(Exception):
    """A saved file that is no file of the kind asked for; its message says why in a few words
    (``is unreadable (EOFError)``, ``is not an mbtrpo checkpoint``)."""


def read_saved(file: Location, format: str, kind: str) -> dict[str, Any]:
    """The dict that :func:`write_saved` wrote to ``file`` with ``"format": format``, read with
    ``weights_only=True`` (plain values only: a crafted file cannot run code); raises
    :class:`UnfitFile` for a file that is unreadable or not ``kind`` (e.g. ``an mbtrpo
    checkpoint``). ``file`` must be a file (the caller decides what else in its place means)."""
    import torch

    try:
        saved = torch.load(io.BytesIO(file.read_bytes()), weights_only=True)
    except Exception as error:  # torch's, pickle's, zipfile's: any file that is not one
        raise UnfitFile(f"is unreadable ({type(error).__name__})") from None
    if not isinstance(saved, dict) or saved.get("format") != format:
        raise UnfitFile(f"is not {kind}")
    return saved


def write_saved(file: Location, saved: dict[str, Any]) -> None:
    """``torch.save`` ``saved`` into ``file`` whole: locally under a temporary name, then
    renamed; on object storage one upload (:meth:`Location.write_bytes`)."""
    import torch

    buffer = io.BytesIO()
    torch.save(saved, buffer)
    file.write_bytes(buffer.getvalue())


def read_teacher(file: Location) -> dict[str, Any]:
    """The saved dict of a shared teacher file; :class:`UnfitFile` when it
    is unreadable, not a shared teacher or not the teacher of its folder's id."""
    saved = read_saved(file, TEACHER_FORMAT, "an mbtrpo shared teacher")
    if saved.get("teacher_id") != file.parent.name:
        raise UnfitFile(f"holds teacher {str(saved.get('teacher_id'))[:40]!r}, not its folder's")
    return saved


def other_code(saved: dict[str, Any], code_version: str, source: str) -> str | None:
    """None when ``saved`` was written under the running ``source`` fingerprint (or, written
    before the fingerprint was kept, by the same ``code_version``); else who wrote it, in words
    (``mbtrpo v0, this is v1``, ``other code or package versions (...)``)."""
    written_source = saved.get("source")
    if written_source is None:  # written before the fingerprint was kept: its version decides
        if saved.get("code_version") == code_version:
            return None
        return f"mbtrpo {saved.get('code_version')}, this is {code_version}"
    if written_source == source:
        return None
    # The commit may be the same (a dirty tree): the fingerprints say what differs.
    return (
        f"other code or package versions (source {str(written_source)[:8]}, this is "
        f"{source[:8]}; mbtrpo {saved.get('code_version')})"
    )


def checkpoint_problem(file: Location, run_id: str) -> tuple[str | None, dict[str, Any]]:
    """Why no code can restore the checkpoint ``file`` of run ``run_id``, in words (unreadable,
    not a checkpoint, another run's), or None; and what it holds (empty when unreadable).
    Whether its state fits its stage and its settings the run's is known only to the run."""
    try:
        saved = read_saved(file, CHECKPOINT_FORMAT, "an mbtrpo checkpoint")
    except UnfitFile as why:
        return str(why), {}
    if saved.get("run_id") != run_id:
        return f"belongs to run {str(saved.get('run_id'))[:40]!r}, not its folder's", saved
    return None, saved


def written_elsewhere(saved: dict[str, Any], task: str) -> str | None:
    """Who wrote the checkpoint ``saved`` of a run of ``task``, in words, when not the code
    that asks (:func:`other_code`; a user's task module counts), else None; None too for a
    user's task not imported here, whose code cannot be compared."""
    from mbtrpo.provenance import code_version, run_source_fingerprint

    try:
        source = run_source_fingerprint(task)
    except Exception:
        return None
    return other_code(saved, code_version(), source)
