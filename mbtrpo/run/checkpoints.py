"""A run's checkpoints in the result store: where an interrupted run goes on from.

    STORE/checkpoints/task=T/method=M/RUN_ID/teacher.pt   after the teacher's latest epoch
                                             learner.pt   after the learner's latest update

Each file is one ``torch.save`` of ``{"format", "run_id", "config_digest", "code_version",
"source", "planning_precision", "spent_s", "state"}`` with a stage's
:data:`~mbtrpo.core.checkpoint.State`, written whole (locally under a temporary name, then
renamed; on object storage one upload), and read with ``weights_only=True``: tensors, numbers,
strings and containers only, so a crafted file cannot run code. They live in the store, so a
run restarted on another machine (a sweep's retried trial, a preempted cluster node) finds them
wherever the store is: local disk, S3 or GCS.

A checkpoint is used only by the run that wrote it (same run id and the same
:func:`config_digest`, the SHA-256 of every setting the run computes with) under the same source
(:func:`~mbtrpo.provenance.source_fingerprint`: the package's code, a user task's module,
Python's version and the computing packages' versions; other code may compute differently).
A commit that changed only documentation, data or tests leaves it usable; another torch build
(``+cpu`` against ``+cu…``) or Python release does not. One written before the fingerprint was
kept needs the same code version (``git describe``). Anything else (a damaged file, a foreign
one, other code, a state that lacks what its stage saves) is set aside with one line naming
it, and the run starts from its beginning; so is one that fails while it is restored, whatever
the reason (:class:`~mbtrpo.core.checkpoint.ResumeError`, raised by the stages'
:func:`~mbtrpo.core.checkpoint.restoring`). A checkpoint written before the digest was kept is
used when everything else fits: its run id (itself a digest of the same settings) and its
source. A finished run's checkpoints are deleted: what it trained is in its artefacts.

A teacher's last epoch is also shared in the store under its teacher id
(:mod:`mbtrpo.run.teachers`), and a run with no checkpoint of its own starts its teacher from a
shared one of its id.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from mbtrpo.core.checkpoint import StageCheckpoints, State
from mbtrpo.core.planning_model import Precision
from mbtrpo.errors import ResultsError
from mbtrpo.results.links import refuse_link
from mbtrpo.results.problems import link_problem
from mbtrpo.results.saved_files import (
    CHECKPOINT_FORMAT,
    UnfitFile,
    other_code,
    read_saved,
    write_saved,
)
from mbtrpo.results.schema import CHECKPOINTS
from mbtrpo.results.storage import Location

if TYPE_CHECKING:
    from mbtrpo.config.experiment import ExperimentConfig
    from mbtrpo.run.teachers import SharedTeacher

FORMAT = CHECKPOINT_FORMAT
STAGES = ("teacher", "learner")
STATE_KEYS: dict[str, tuple[str, ...]] = {
    "teacher": (  # mbtrpo.core.teacher_state.teacher_checkpoint's
        "random_data", "pretrain", "planner_data", "rewards", "ends", "epochs", "episodes",
        "open_episode", "open_collisions", "replans_per_step", "labels", "network",
        "optimizer", "training_stream", "planner_stream", "environment", "global_streams",
    ),
    "learner": (  # mbtrpo.core.learner_state.learner_checkpoint's
        "num_timesteps", "n_updates", "episode_num", "last_obs", "last_episode_starts",
        "ep_info_buffer", "policy", "critic_optimizer", "normaliser", "environments",
        "global_streams", "progress",
    ),
}  # fmt: skip
"""What each stage's state holds: one that lacks any of it (or holds it in another kind) is
not continued from."""


def config_digest(config: ExperimentConfig) -> str:
    """The SHA-256 (64 hex digits) of every setting ``config``'s run computes with: the whole
    configuration as :meth:`~mbtrpo.config.experiment.ExperimentConfig.canonical_json` gives it,
    less where and how the run executes (``device``, ``artifacts``, ``checkpoints``) and the
    sections its method never reads. Unlike the run id, no default is left out and no digit is
    cut; ``dynamics.planning_precision: auto`` stays unresolved (the precision it resolved to is
    kept beside it, in the checkpoint's ``planning_precision``)."""
    values = json.loads(config.canonical_json())
    for key in ("device", "artifacts", "checkpoints", *config.unused_sections()):
        values.pop(key, None)
    canonical = json.dumps(values, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def unfit_state(stage: str, state: Any) -> str | None:
    """Why ``state`` cannot be ``stage``'s saved state, in a few words (``lacks 'epochs'``), or
    None when it holds everything its stage saves, in the kinds the run reads first."""
    if not isinstance(state, dict):
        return f"holds no {stage} state"
    missing = [key for key in STATE_KEYS[stage] if key not in state]
    if missing:
        return f"lacks {', '.join(repr(key) for key in missing[:3])} of the {stage}'s state"
    if stage == "teacher" and not isinstance(state["epochs"], list | tuple):
        return "holds a teacher state whose 'epochs' is no list"
    if stage == "learner" and (
        not isinstance(state["num_timesteps"], int) or isinstance(state["num_timesteps"], bool)
    ):
        return "holds a learner state whose 'num_timesteps' is no whole number"
    return None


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
        digest: str | None = None,
    ) -> None:
        self.root = store_root
        self.folder = store_root / CHECKPOINTS / f"task={task}" / f"method={method}" / run_id
        self.run_id = run_id
        self.digest = digest
        """:func:`config_digest` of the run's configuration (None: not compared)."""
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
        self.shared: SharedTeacher | None = None
        """The shared teacher of the run's teacher id (:mod:`mbtrpo.run.teachers`), set by the run:
        a teacher without a checkpoint of its own starts from it, and a teacher's last epoch is
        shared there."""
        self.teacher_shared = False
        """Whether :meth:`stage` gave the teacher the shared teacher to start from."""
        self._take_shared = True
        self.on_saved: Callable[[str], None] | None = None
        """Called with one line after each checkpoint is written (the run's progress bar)."""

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
        refuse_link(self.root, file)  # never a checkpoint from elsewhere
        if not file.is_file() and file.exists():
            # A folder in its place: the first save would fail, hours into the run.
            raise ResultsError(
                f"checkpoint {file} is not a file; `mbtrpo check --repair` moves it aside"
            )
        if not file.is_file():
            return None
        try:
            saved = read_saved(file, FORMAT, "an mbtrpo checkpoint")
        except UnfitFile as why:
            self.notice(f"checkpoint {file} {why}; not used")
            return None
        if saved.get("run_id") != self.run_id:
            self.notice(
                f"checkpoint {file} belongs to run {str(saved.get('run_id'))[:40]!r}; not used"
            )
            return None
        digest = saved.get("config_digest")  # absent in checkpoints written before it was kept
        if digest is not None and self.digest is not None and digest != self.digest:
            self.notice(
                f"checkpoint {file} was written under other settings (configuration "
                f"{str(digest)[:8]}, this run's is {self.digest[:8]}); not used"
            )
            return None
        unfit = unfit_state(stage, saved.get("state"))
        if unfit is not None:
            self.notice(f"checkpoint {file} {unfit}; not used")
            return None
        written = other_code(saved, self.code_version, self.source)
        if written is not None:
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
            refuse_link(self.root, file)  # never written elsewhere through a linked folder
            write_saved(
                file,
                {
                    "format": FORMAT,
                    "run_id": self.run_id,
                    "config_digest": self.digest,
                    "code_version": self.code_version,
                    "source": self.source,
                    "planning_precision": self.planning_precision,
                    "spent_s": list(self.clock()) if self.clock is not None else None,
                    "state": state,
                },
            )
            if self.on_saved is not None:
                self.on_saved(f"checkpoint written: {_progress_of(stage, state)} ({file})")

        return save

    def exists(self) -> bool:
        return any(self._file(stage).is_file() for stage in STAGES)

    def continued_from(self) -> list[Location]:
        """The checkpoint files the run continues from (those :meth:`load` found fit)."""
        return [self._file(stage) for stage, state in self._loaded.items() if state is not None]

    def stage(self, stage: str, every: int) -> StageCheckpoints:
        """What ``stage`` resumes from (:meth:`load`) and saves to, every ``every`` epochs or
        updates. The teacher resumes from the :attr:`shared` teacher when it has no checkpoint
        of its own, and its last epoch's state is shared too."""
        resume, save = self.load(stage), self.saver(stage)
        shared = self.shared
        if stage != "teacher" or shared is None:
            return StageCheckpoints(resume, save, every)
        if resume is None and self._take_shared:
            resume = shared.load(self.planning_precision)
            self.teacher_shared = resume is not None

        def save_and_share(state: State) -> None:
            save(state)  # the run's own first: what it continues from if killed now
            if len(state["epochs"]) >= shared.epochs:
                shared.offer(state, self.planning_precision)

        return StageCheckpoints(resume, save_and_share, every)

    def start_over(self) -> None:
        """Delete the checkpoints and take no shared teacher: the run starts from its
        beginning (what it continued from could not be continued exactly). A shared teacher it
        had taken is removed too, so that the teacher this run makes replaces it: otherwise
        every later run of its id would fail to continue it and make the teacher again."""
        if self.teacher_shared and self.shared is not None:
            with contextlib.suppress(OSError, pa.ArrowException):
                self.shared.file.delete()
        self.delete()
        self._take_shared = False

    def delete(self) -> None:
        """Remove the run's checkpoints (its finished rows and artefacts hold what is kept; a
        shared teacher stays)."""
        self._loaded = {stage: None for stage in STAGES}
        self.teacher_shared = False
        if link_problem(self.root, self.folder) is not None:
            return  # nothing is deleted through a link (`mbtrpo check` names it)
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


def _progress_of(stage: str, state: State) -> str:
    """How far a stage's checkpoint ``state`` is: the teacher's epochs, the learner's steps."""
    if stage == "teacher":
        return f"teacher after epoch {len(state.get('epochs', []))}"
    return f"learner after {state.get('num_timesteps', '?')} TRPO steps"


def resume_line(
    teacher: State | None, learner: State | None, shared: str | None = None
) -> str | None:
    """Where a resumed run goes on from (``learner step 20480``), or None for a new run;
    ``shared``: the teacher id of the shared teacher its teacher starts from."""
    taken = f"its teacher is shared in the store (teacher {shared})" if shared else None
    if learner is not None:
        step = int(learner["num_timesteps"])
        return f"continuing from its checkpoint at learner step {step}" + (
            f"; {taken}" if taken else ""
        )
    if taken is not None:
        return f"{taken}: no teacher epoch runs"
    if teacher is not None:
        return f"continuing from its checkpoint after teacher epoch {len(teacher['epochs'])}"
    return None
