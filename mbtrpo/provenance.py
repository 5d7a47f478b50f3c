"""Where a run's numbers came from: the code, the packages and the CPU that made them.

- :func:`code_version`: ``git describe`` of the checkout (or the package's version), kept in
  every ``runs`` row;
- :func:`package_versions`: Python's, the packages' and the CPU's, kept in every row too;
- :func:`source_fingerprint`: what a checkpoint must match to be continued. The digest of the
  package's own source files (but the report's, :data:`NOT_COMPUTING`) and of the versions of
  the packages that compute, so that a checkpoint goes on under a later commit that changed
  only documentation, data, tests or the report (which ``git describe`` would call another
  version), and is refused where any code that computes changed.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import secrets
import subprocess
from importlib import metadata
from pathlib import Path

PACKAGES = (
    "mbtrpo",
    "torch",
    "gymnasium",
    "mujoco",
    "numpy",
    "scipy",
    "pandas",
    "pyarrow",
    "pydantic",
    "stable-baselines3",
    "sb3-contrib",
    "ray",
    "optuna",
)
CPU_FEATURES = (
    "avx",
    "avx2",
    "fma",
    "avx_vnni",
    "avx512f",
    "avx512_vnni",
    "avx512_bf16",
    "amx_tile",
    "amx_bf16",
    "amx_int8",
)
"""CPU flags that change torch's kernels (and so speed, and int8 planning's arithmetic): int8
pays where fbgemm finds VNNI (README: on an AVX2-only CPU it was no faster than float32)."""


def cpu_description(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The CPU model and its vector extensions, e.g. ``Intel Xeon ... (avx2, avx512f)``."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
                break
    except OSError:
        pass
    present = [flag for flag in CPU_FEATURES if flag in flags]
    return f"{model} ({', '.join(present)})" if present else model


@functools.cache
def code_version() -> str:
    """``git describe`` of the source tree when it is a checkout, else the package version."""
    source = Path(__file__).resolve().parent.parent
    try:
        described = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=source,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        described = ""
    return described or f"mbtrpo-{metadata.version('mbtrpo')}"


@functools.cache
def package_versions() -> str:
    """JSON object of the versions of Python and the packages that shape the results, and of
    the CPU (``cpu``: runs on different CPUs differ in speed, and int8 kernels differ)."""
    versions = {"python": platform.python_version(), "cpu": cpu_description()}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return json.dumps(versions, sort_keys=True)


PACKAGE_DIR = Path(__file__).resolve().parent
"""The ``mbtrpo`` package's folder."""
COMPUTING_PACKAGES = (
    "torch",
    "gymnasium",
    "mujoco",
    "numpy",
    "scipy",
    "stable-baselines3",
    "sb3-contrib",
)
"""The packages whose arithmetic a run's numbers pass through (the rest store or schedule)."""
NOT_COMPUTING = ("report",)
"""Folders of the package that no run imports (``tests/test_checkpoints.py`` checks it), left
out of :func:`source_fingerprint`: the report reads finished rows only, and it is what changes
most while a long experiment runs, so a commit to it does not make the experiment's
checkpoints and shared teachers those of other code."""


def python_files(package: Path, left_out: tuple[str, ...] = ()) -> list[tuple[str, Path]]:
    """(path inside ``package``, path) of every ``.py`` file below it, sorted, but those in its
    top-level folders named in ``left_out``; linked folders are followed (``Path.rglob`` would
    skip them). Hidden names are left out: no module can be imported from one, and an editor's
    lock file (``.#factory.py``, a dangling link) would make every fingerprint unreadable."""
    found = []
    for folder, folders, names in os.walk(package, followlinks=True):
        top = Path(folder) == package
        folders[:] = [
            name for name in folders if not name.startswith(".") and not (top and name in left_out)
        ]
        for name in names:
            if name.endswith(".py") and not name.startswith("."):
                path = Path(folder) / name
                found.append((path.relative_to(package).as_posix(), path))
    return sorted(found)


@functools.cache
def source_fingerprint(package: Path = PACKAGE_DIR, task_files: tuple[Path, ...] = ()) -> str:
    """sha256 (hex) over Python's version, the versions of :data:`COMPUTING_PACKAGES`, every
    ``.py`` file of ``package`` outside :data:`NOT_COMPUTING` (its path inside it, then its
    bytes) and ``task_files`` (the code of a task registered from outside the package, whose
    code a run computes with too: :func:`mbtrpo.tasks.base.task_source_files`).

    A file that cannot be read (a dangling link, no permission) makes a fingerprint of this
    process alone, which no checkpoint matches: the run starts over rather than trusting code
    it could not see."""
    digest = hashlib.sha256()
    versions = {"python": platform.python_version()}
    for name in COMPUTING_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    digest.update(json.dumps(versions, sort_keys=True).encode())
    own = python_files(package, NOT_COMPUTING)
    files = [*own, *((f"task:{path}", path) for path in task_files)]
    for name, path in files:
        try:
            content = path.read_bytes()
        except OSError:
            return f"unreadable-{name}-{secrets.token_hex(8)}"
        # Lengths first, so that no two file sets give one byte stream.
        encoded = name.encode()
        digest.update(len(encoded).to_bytes(8, "big") + encoded)
        digest.update(len(content).to_bytes(8, "big") + content)
    return digest.hexdigest()


def run_source_fingerprint(task: str) -> str:
    """:func:`source_fingerprint` of the code a run of ``task`` computes with: the package's,
    and a user's task's own module and package too (a built-in task adds none)."""
    from mbtrpo.tasks import BUILT_IN_TASKS
    from mbtrpo.tasks.base import task_source_files

    task_files = () if task in BUILT_IN_TASKS else task_source_files(task)
    return source_fingerprint(task_files=task_files)
