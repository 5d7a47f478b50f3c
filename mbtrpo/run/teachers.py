"""Teachers shared between runs: a finished teacher kept in the store under its teacher id.

    STORE/teachers/task=T/TEACHER_ID/teacher.pt

The teacher of a run depends on a part of its configuration only (:func:`teacher_id`): the
task, the seed, the planner, the model and the teacher's own settings, not what is done with the
teacher afterwards. ``eff-planner`` and every ``mbtrpo`` variant of one seed (another
``transfer.samples``, ``transfer.log_std``, learner) compute the very same teacher, as do
``rs-planner`` and ``mbmf``; on HalfCheetah that teacher is about an hour of a run. So a run
whose teacher finishes its last epoch also writes that epoch's state here
(:meth:`SharedTeacher.offer`), and a later run of the same teacher id with no checkpoint of its
own starts its teacher from it (:meth:`SharedTeacher.load`): the teacher restores everything
and runs no epoch, and the run goes on exactly as if it had made the teacher (the rows are the
same; the restored epochs keep the wall times they were made in).

Each file is one ``torch.save`` of ``{"format", "teacher_id", "code_version", "source",
"planning_precision", "state"}``, ``state`` the teacher's :data:`~mbtrpo.core.checkpoint.State`
after its last epoch, written whole (:func:`~mbtrpo.results.saved_files.write_saved`) and read with
``weights_only=True`` (:func:`~mbtrpo.results.saved_files.read_saved`), as a run's checkpoints are.
It is used only under the same source fingerprint and planning precision; anything else (damaged,
foreign, other code) is named in one line and not used, and a run that made its own teacher then
replaces it. Sharing is part of the checkpoints (``checkpoints.enabled``, the default): a run
without them neither takes nor leaves a teacher. Shared teachers are kept when runs finish.

This module imports no torch until a teacher is read or written: a sweep's driver orders its
runs by teacher with it (:mod:`mbtrpo.sweep.teacher_order`), and imports torch only to read the
teachers of a local store that its runs would take, to set aside those written by other code
(:func:`made_by_this_code`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from typing import TYPE_CHECKING

import pyarrow as pa

from mbtrpo.results.problems import link_problem
from mbtrpo.results.saved_files import (
    TEACHER_FILE,
    TEACHER_FORMAT,
    UnfitFile,
    read_teacher,
    write_saved,
)
from mbtrpo.results.schema import TEACHERS
from mbtrpo.results.storage import Location

if TYPE_CHECKING:
    from mbtrpo.config.experiment import ExperimentConfig
    from mbtrpo.core.checkpoint import State


def teacher_id(config: ExperimentConfig) -> str | None:
    """The first 16 hex digits of the SHA-256 of what ``config``'s teacher computes from (None:
    its method has no planner): the task and its options, the seed, the planner's kind, the
    ``dynamics`` section, the planner's own section and the ``teacher`` section. Not the method
    (``rs-planner`` and ``mbmf`` share teachers, ``eff-planner`` and ``mbtrpo`` too), nor the
    transfer and learner settings, nor where or how the run executes (device, threads,
    artefacts, checkpoints)."""
    kind = config.method_record.planner
    if kind is None:
        return None
    values = config.model_dump(mode="json", warnings=False)
    computed = {
        "task": config.task,
        "task_options": values["task_options"],
        "seed": config.seed,
        "planner": kind.value,
        "dynamics": values["dynamics"],
        "planner_settings": values[kind.value],
        "teacher": values["teacher"],
    }
    canonical = json.dumps(computed, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def shared_teacher_id(config: ExperimentConfig) -> str | None:
    """``config``'s :func:`teacher_id` where its run shares its teacher through the store, else
    None: sharing needs checkpoints (``checkpoints.enabled``) and a teacher epoch (a teacher of
    no epochs saves no state)."""
    if not config.checkpoints.enabled or config.teacher.epochs == 0:
        return None
    return teacher_id(config)


def teacher_file(root: Location, task: str, shared_id: str) -> Location:
    """Where the shared teacher ``shared_id`` of ``task`` lies in the store at ``root``."""
    return root / TEACHERS / f"task={task}" / shared_id / TEACHER_FILE


def teachers_in_store(root: Location) -> set[tuple[str, str]]:
    """``(task, teacher id)`` of every file in a shared teacher's place in the store at ``root``,
    from one listing (not read: :func:`made_by_this_code` reads one; a run checks the file it
    uses)."""
    found = set()
    for file in (root / TEACHERS).files():
        parts = file.parts_below(root)
        if len(parts) == 4 and parts[1].startswith("task=") and parts[3] == TEACHER_FILE:
            found.add((parts[1].removeprefix("task="), parts[2]))
    return found


class SharedTeacher:
    """The shared teacher of one teacher id in a store, as one run takes (:meth:`load`) and
    leaves (:meth:`offer`) it."""

    def __init__(
        self,
        store_root: Location,
        task: str,
        shared_id: str,
        epochs: int,
        code_version: str,
        source: str,
        notice: Callable[[str], None] | None = None,
    ) -> None:
        self.root = store_root
        self.file = teacher_file(store_root, task, shared_id)
        self.teacher_id = shared_id
        self.epochs = epochs
        """The teacher's epochs (``teacher.epochs``): a state of that many is its last."""
        self.code_version = code_version
        self.source = source
        """:func:`~mbtrpo.provenance.source_fingerprint` of the code running the run."""
        self.notice = notice or (lambda line: None)

    def load(self, planning_precision: str | None) -> State | None:
        """The shared teacher's last state when it is there and fit for a run of this code
        planning in ``planning_precision`` (``auto`` resolved), else None (one notice line for a
        file that is there but not used)."""
        if link_problem(self.root, self.file) is not None:
            self.notice(f"shared teacher {self.file}: a symbolic link on its way; not used")
            return None
        if not self.file.exists():
            return None
        why = self._unfit(planning_precision)
        if isinstance(why, str):
            self.notice(f"shared teacher {self.file} {why}; not used: the run makes its own")
            return None
        return why

    def _unfit(self, planning_precision: str | None) -> State | str:
        """The shared state, or why it is not used, in words."""
        from mbtrpo.results.saved_files import other_code
        from mbtrpo.run.checkpoints import unfit_state

        if not self.file.is_file():
            return "is not a file"
        try:
            saved = read_teacher(self.file)
        except UnfitFile as why:
            return str(why)
        written = other_code(saved, self.code_version, self.source)
        if written is not None:
            return f"was written by {written}"
        if saved.get("planning_precision") != planning_precision:
            precision = str(saved.get("planning_precision"))[:20]
            return f"planned in {precision}, this run plans in {planning_precision}"
        state = saved.get("state")
        unfit = unfit_state("teacher", state)
        if unfit is not None:
            return unfit
        assert isinstance(state, dict)  # what unfit_state vouched for
        if len(state["epochs"]) != self.epochs:
            return f"is not a teacher of {self.epochs} epochs"
        return state

    def offer(self, state: State, planning_precision: str | None) -> None:
        """Share ``state``, the teacher's state after its last epoch, unless a teacher this code
        can use is there already (another run's of the same id: the same teacher). One that it
        cannot use (damaged, foreign, other code) is replaced. A write that fails is one notice
        line: the run itself goes on."""
        if link_problem(self.root, self.file) is not None:
            return  # never written elsewhere through a linked folder
        if self.file.exists():
            present = self._unfit(planning_precision)
            if not isinstance(present, str) or present.startswith("planned in"):
                return  # the same teacher, or one of another precision the first run made
        try:
            write_saved(
                self.file,
                {
                    "format": TEACHER_FORMAT,
                    "teacher_id": self.teacher_id,
                    "code_version": self.code_version,
                    "source": self.source,
                    "planning_precision": planning_precision,
                    "state": state,
                },
            )
        except (OSError, pa.ArrowException) as error:
            from mbtrpo.errors import error_line

            self.notice(f"shared teacher {self.file} not written ({error_line(error)})")


def made_by_this_code(root: Location, task: str, shared_id: str) -> bool:
    """Whether the shared teacher ``shared_id`` of ``task`` in the store at ``root`` was
    written by the running code (:func:`~mbtrpo.provenance.run_source_fingerprint`), so that a
    run would take it. A file that cannot be read, or was written by other code (a commit
    since, other package versions), is not: the runs of its id make the teacher again, and the
    first of them replaces it.

    Reads the whole file (torch, tens of MB for a HalfCheetah teacher) on a local store only;
    on object storage every listed teacher counts as this code's, unread (a download each,
    before any run, would cost more than it saves). It cannot see the planning precision a
    run resolves ``auto`` to, nor a cluster whose workers run other package versions than the
    driver: such a teacher still counts as present, and its runs each make their own."""
    if root.local is None:
        return True
    from mbtrpo.provenance import code_version, run_source_fingerprint
    from mbtrpo.results.saved_files import other_code

    file = teacher_file(root, task, shared_id)
    if link_problem(root, file) is not None or not file.is_file():
        return False
    try:
        saved = read_teacher(file)
    except UnfitFile:
        return False
    return other_code(saved, code_version(), run_source_fingerprint(task)) is None
