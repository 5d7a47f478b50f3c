"""What a store's check finds of the folders beside its tables: each ``ok`` run's artefacts,
artefact folders of unfinished writes, and the checkpoints of runs (:mod:`mbtrpo.results.check`).
"""

from __future__ import annotations

import io
import zipfile
import zlib

from mbtrpo.config.method_table import METHODS
from mbtrpo.errors import error_line
from mbtrpo.results.problems import FileContent, Problem, RunFile, link_problem, shown
from mbtrpo.results.schema import (
    ARTIFACTS,
    CHECKPOINTS,
    artifacts_folder,
    file_digest,
    parse_manifest,
)
from mbtrpo.results.storage import Location

_POLICY_FILES = ("trpo_policy.pt", "trpo.zip")
"""A learner's policy: as written now, or as an earlier mbtrpo wrote it (sb3's pickles)."""


def artifact_problems(
    root: Location, file: RunFile, content: FileContent, hashes: bool
) -> list[Problem]:
    """What is wrong with an ``ok`` run's artefact folder (nothing: an empty list). A row that
    names any folder but its own place is damage of the row itself: nothing outside the store
    is looked at (or quarantined). With ``hashes``, each file's size and SHA-256 is compared
    with the row's ``artifacts_sha256`` (without, only the names)."""
    folder = content.folder
    assert folder is not None
    expected = artifacts_folder(file.task, file.method, file.run_id)
    if folder != expected:
        place = folder if folder.isprintable() else repr(folder)
        problem = f"names artefacts at {place[:80]}, not its own place {expected}"
        return [Problem(file.path, problem, damage=True)]
    path = root / folder
    link = link_problem(root, path)
    if link is not None:
        return [link]
    if not path.is_dir():
        return [Problem(path, f"run {file.run_id}'s artefacts are missing", damage=True)]
    entries = path.children()
    links = [e for e in entries if e.local is not None and e.local.is_symlink()]
    if links:
        return [Problem(links[0], "a symbolic link, not an artefact (never followed)", True)]
    present = {e.name for e in entries if not e.name.startswith(".")}
    method = METHODS.get(file.method)
    wanted = ["config.json"]
    if method is not None and method.planner is not None:
        wanted.append("dynamics.pt")
    if method is not None and method.transfers:
        wanted.append("cloned_policy.pt")
    missing = [name for name in wanted if name not in present]
    if method is not None and method.learner and not present & set(_POLICY_FILES):
        missing.append(_POLICY_FILES[0])
    if missing:
        return [Problem(path, f"artefacts without {', '.join(missing)}", damage=True)]
    if content.manifest is None:  # written before artifacts_sha256: what the files can tell
        if not hashes:
            return []
        archives = [path / name for name in sorted(present) if name.endswith(ARCHIVES)]
        return _config_problem(path / "config.json", file.run_id) + [
            problem for archive in archives for problem in _archive_problem(archive)
        ]
    try:
        manifest = parse_manifest(content.manifest)
    except ValueError as error:
        return [Problem(file.path, f"its artifacts_sha256 is damaged ({error})", damage=True)]
    if present != set(manifest):
        odd = sorted(present ^ set(manifest))
        names = ", ".join(shown(name) for name in odd)
        return [Problem(path, f"artefacts not as recorded in its runs row ({names})", True)]
    if hashes:
        for name in sorted(present):
            if file_digest((path / name).read_bytes()) != manifest[name]:
                what = f"artefact {name} is not as written (its size or SHA-256 differs)"
                return [Problem(path, what, damage=True)]
    return []


def config_damage(data: bytes, run_id: str) -> str | None:
    """What is wrong with ``data`` as run ``run_id``'s ``config.json`` (not a configuration, or
    another run's), in a few words; None for the run's own. Without a manifest this is what
    keeps a loader from loading another run's settings under this run's id."""
    from mbtrpo.config.experiment import ExperimentConfig

    try:
        found = ExperimentConfig.from_stored(data.decode()).run_id()
    except (ValueError, TypeError, RecursionError) as error:  # UnicodeDecodeError: a ValueError
        return f"not a configuration ({error_line(error, limit=80)})"
    return None if found == run_id else f"the configuration of run {found}, not {run_id}"


def _config_problem(config_file: Location, run_id: str) -> list[Problem]:
    """Artefacts without a manifest: their ``config.json`` must at least be the run's own
    configuration (:func:`config_damage`)."""
    try:
        damage = config_damage(config_file.read_bytes(), run_id)
    except OSError as error:
        damage = f"not a configuration ({error_line(error, limit=80)})"
    return [] if damage is None else [Problem(config_file, damage, damage=True)]


ARCHIVES = (".pt", ".npz", ".zip")
"""Artefacts that are zip archives (torch.save's format, numpy's and sb3's): each member carries
a CRC-32, so a truncated or altered file shows without a manifest."""


def archive_damage(data: bytes) -> str | None:
    """What is wrong with ``data`` as a zip archive (a central directory or a member's CRC-32
    that does not match), in a few words; None for a whole archive."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as opened:
            broken = opened.testzip()
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, NotImplementedError) as error:
        return f"not a whole archive ({error_line(error, limit=80)})"
    return None if broken is None else f"not a whole archive (member {shown(broken)} is damaged)"


def _archive_problem(archive: Location) -> list[Problem]:
    damage = archive_damage(archive.read_bytes())
    return [] if damage is None else [Problem(archive, damage, damage=True)]


def checkpoint_folders(root: Location) -> list[Location]:
    """The runs' folders under ``checkpoints/`` (``task=T/method=M/RUN_ID``); an unfinished run
    with one continues from it when it is run again."""
    folders = []
    for tasks in (root / CHECKPOINTS).children():
        if not tasks.name.startswith("task=") or link_problem(root, tasks) is not None:
            continue
        for partition in (p for p in tasks.children() if p.name.startswith("method=")):
            if link_problem(root, partition) is None:
                folders += [f for f in partition.children() if link_problem(root, f) is None]
    return folders


def artifact_leftovers(root: Location, committed: set[str]) -> list[Problem]:
    """Artefact folders of unfinished writes: hidden staging folders (local), and on object
    storage folders of runs without a ``runs`` row (an upload a kill cut short)."""
    problems = []
    for tasks in (root / ARTIFACTS).children():
        if not tasks.name.startswith("task=") or link_problem(root, tasks) is not None:
            continue
        for partition in (p for p in tasks.children() if p.name.startswith("method=")):
            if link_problem(root, partition) is not None:
                continue
            for entry in partition.children():
                if entry.name.startswith(".") and entry.name.endswith((".tmp", ".old")):
                    problems.append(
                        Problem(entry, "artefacts of an unfinished write", damage=False)
                    )
                elif root.remote and entry.name not in committed:
                    problems.append(
                        Problem(entry, "artefacts of a run without a runs row", damage=False)
                    )
    return problems
