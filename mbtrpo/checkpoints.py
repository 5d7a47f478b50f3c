"""A run's checkpoints in the result store: where an interrupted run goes on from.

    STORE/checkpoints/task=T/method=M/RUN_ID/teacher.pt   after the teacher's latest epoch
                                             learner.pt   after the learner's latest update

Each file is one ``torch.save`` of ``{"format", "run_id", "code_version", "source",
"planning_precision", "spent_s", "state"}`` with a stage's
:data:`~mbtrpo.core.checkpoint.State`, written whole (locally under a temporary name, then
renamed; on object storage one upload), and read with ``weights_only=True``: tensors, numbers,
strings and containers only, so a crafted file cannot run code. They live in the store, so a
run restarted on another machine (a sweep's retried trial, a preempted cluster node) finds them
wherever the store is: local disk, S3 or GCS.

A checkpoint is used only by the run that wrote it (same run id) under the same source
(:func:`~mbtrpo.provenance.source_fingerprint`: the package's code, a user task's module,
Python's version and the computing packages' versions; other code may compute differently).
A commit that changed only documentation, data or tests leaves it usable; another torch build
(``+cpu`` against ``+cu…``) or Python release does not. One written before the fingerprint was
kept needs the same code version (``git describe``). Anything else (a damaged file, a foreign
one, other code) is set aside with one line, and the run starts from its beginning. A finished
run's checkpoints are deleted: what it trained is in its artefacts.
"""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Callable

import pyarrow as pa
import torch

from mbtrpo.core.checkpoint import StageCheckpoints, State
from mbtrpo.core.planning_model import Precision
from mbtrpo.errors import ResultsError
from mbtrpo.results.schema import CHECKPOINTS
from mbtrpo.results.storage import Location

FORMAT = "mbtrpo-checkpoint-1"
STAGES = ("teacher", "learner")


class RunCheckpoints:
    """The checkpoints of one run: :meth:`load` a stage's state, :meth:`saver` for a stage,
    :meth:`delete` them all."""

    def __init__(
        self,
        store_root: Location,
        task: str,
        method: str,
        run_id: str,
        code_version: str,
        source: str,
        notice: Callable[[str], None] | None = None,
    ) -> None:
        self.folder = store_root / CHECKPOINTS / f"task={task}" / f"method={method}" / run_id
        self.run_id = run_id
        self.code_version = code_version
        self.source = source
        """:func:`~mbtrpo.provenance.source_fingerprint` of the code running the run."""
        self.notice = notice or (lambda line: None)
        self.planning_precision: str | None = None
        """The precision the run's planners run in (``auto`` resolved): read from a checkpoint
        by :meth:`load`, set by the run before it saves one."""
        self._loaded: dict[str, State | None] = {}
        self.clock: Callable[[], tuple[float, float]] | None = None
        """The run's (wall, CPU) seconds so far, set by the run: saved with each checkpoint."""
        self.spent: tuple[float, float] = (0.0, 0.0)
        """The (wall, CPU) seconds the interrupted run had spent by its latest checkpoint that
        :meth:`load` read: a continued run's times count them."""

    def _file(self, stage: str) -> Location:
        assert stage in STAGES
        return self.folder / f"{stage}.pt"

    def load(self, stage: str) -> State | None:
        """The saved state of ``stage``, or None when there is none fit to continue from (read
        once; a saved ``planning_precision`` is taken over)."""
        if stage not in self._loaded:
            self._loaded[stage] = self._read(stage)
        return self._loaded[stage]

    def saved_precision(self) -> Precision | None:
        """The precision the interrupted run's planners ran in, if a checkpoint says."""
        self.load("teacher")
        if self.planning_precision == "float32":
            return "float32"
        if self.planning_precision == "int8":
            return "int8"
        return None  # none saved (or not a precision: the choice is measured again)

    def _read(self, stage: str) -> State | None:
        file = self._file(stage)
        if not file.is_file() and file.exists():
            # A folder in its place: the first save would fail, hours into the run.
            raise ResultsError(
                f"checkpoint {file} is not a file; `mbtrpo check --repair` moves it aside"
            )
        try:
            if not file.is_file():
                return None
            saved = torch.load(io.BytesIO(file.read_bytes()), weights_only=True)
        except Exception as error:  # torch's, pickle's, zipfile's: any file that is not one
            self.notice(f"checkpoint {file} is unreadable ({type(error).__name__}); not used")
            return None
        if not isinstance(saved, dict) or saved.get("format") != FORMAT:
            self.notice(f"checkpoint {file} is not an mbtrpo checkpoint; not used")
            return None
        if saved.get("run_id") != self.run_id:
            self.notice(f"checkpoint {file} belongs to run {saved.get('run_id')!r}; not used")
            return None
        source = saved.get("source")
        if source is None:  # written before the fingerprint was kept: its code version decides
            fits = saved.get("code_version") == self.code_version
        else:
            fits = source == self.source
        if not fits:
            if source is None:
                written = f"mbtrpo {saved.get('code_version')}, this is {self.code_version}"
            else:  # the commit may be the same (a dirty tree): the fingerprints say what differs
                written = (
                    f"other code or package versions (source {str(source)[:8]}, this is "
                    f"{self.source[:8]}; mbtrpo {saved.get('code_version')})"
                )
            self.notice(
                f"checkpoint {file} was written by {written}; the run starts again from its "
                "beginning"
            )
            return None
        precision = saved.get("planning_precision")
        if isinstance(precision, str):
            self.planning_precision = precision
        spent = saved.get("spent_s")  # absent in checkpoints written before it was kept
        if isinstance(spent, list | tuple) and len(spent) == 2:
            wall, cpu = (float(x) if isinstance(x, int | float) else 0.0 for x in spent)
            if math.isfinite(wall) and math.isfinite(cpu) and wall >= 0 and cpu >= 0:
                self.spent = max(self.spent, (wall, cpu))  # the later of the two stages
        state: State = saved["state"]
        return state

    def saver(self, stage: str) -> Callable[[State], None]:
        """A function that writes ``stage``'s state (replacing the previous one)."""
        file = self._file(stage)

        def save(state: State) -> None:
            buffer = io.BytesIO()
            torch.save(
                {
                    "format": FORMAT,
                    "run_id": self.run_id,
                    "code_version": self.code_version,
                    "source": self.source,
                    "planning_precision": self.planning_precision,
                    "spent_s": list(self.clock()) if self.clock is not None else None,
                    "state": state,
                },
                buffer,
            )
            file.write_bytes(buffer.getvalue())

        return save

    def exists(self) -> bool:
        return any(self._file(stage).is_file() for stage in STAGES)

    def stage(self, stage: str, every: int) -> StageCheckpoints:
        """What ``stage`` resumes from (:meth:`load`) and saves to, every ``every`` epochs or
        updates."""
        return StageCheckpoints(self.load(stage), self.saver(stage), every)

    def delete(self) -> None:
        """Remove the run's checkpoints (its finished rows and artefacts hold what is kept)."""
        self._loaded = {stage: None for stage in STAGES}
        for stage in STAGES:
            with contextlib.suppress(OSError, pa.ArrowException):
                self._file(stage).delete()
        if self.folder.remote:  # object storage has no folders to leave behind
            return
        folder = self.folder  # RUN_ID, method=, task=, checkpoints: each removed once empty
        for _ in range(4):
            with contextlib.suppress(OSError):
                folder.path.rmdir()
            folder = folder.parent


def resume_line(teacher: State | None, learner: State | None) -> str | None:
    """Where a resumed run goes on from (``learner step 20480``), or None for a new run."""
    if learner is not None:
        return f"continuing from its checkpoint at learner step {int(learner['num_timesteps'])}"
    if teacher is not None:
        return f"continuing from its checkpoint after teacher epoch {len(teacher['epochs'])}"
    return None
