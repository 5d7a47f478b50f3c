"""What ``mbtrpo check`` says of the runs' checkpoints (``checkpoints/task=T/method=M/RUN_ID/``).

None of them is damage: a checkpoint is never counted in any result, and a run that cannot use
one sets it aside itself and starts over. They are *leftovers* that ``--repair`` moves aside:

- the checkpoints of a finished run (its artefacts hold what it trained);
- what is not a file in a checkpoint's place (a run's first save there would fail);
- read by ``mbtrpo check`` itself (``read``): a checkpoint no run could continue from —
  unreadable, not a checkpoint, another run's
  (:func:`~mbtrpo.results.saved_files.checkpoint_problem`).

One written by other code than the one checking is no leftover — the code that wrote it (a
sweep resumed from a clone pinned at its commit) continues from it, and ``--repair`` must not
take it away — but a note on standard error says so, so that whoever resumes a long run from
another commit learns before the run that it would start over.
"""

from __future__ import annotations

import sys

from mbtrpo.errors import printable
from mbtrpo.results.artifact_check import checkpoint_folders
from mbtrpo.results.problems import Problem
from mbtrpo.results.saved_files import checkpoint_problem, written_elsewhere
from mbtrpo.results.storage import Location


def checkpoint_problems(root: Location, finished: set[str], read: bool) -> list[Problem]:
    """The leftovers among ``root``'s checkpoints (see the module's docstring); ``finished``:
    the run ids of the finished runs."""
    problems: list[Problem] = []
    for folder in checkpoint_folders(root):
        if folder.name in finished:
            problems.append(Problem(folder, "checkpoints of a finished run", damage=False))
            continue
        task = folder.parent.parent.name.removeprefix("task=")
        for entry in folder.children():
            if not entry.name.endswith(".pt"):
                continue
            if not entry.is_file():
                problems.append(Problem(entry, "a checkpoint that is not a file", damage=False))
            elif read:
                why, saved = checkpoint_problem(entry, folder.name)
                if why is not None:
                    line = f"a checkpoint that {why}: its run would start over"
                    problems.append(Problem(entry, line, damage=False))
                elif (writer := written_elsewhere(saved, task)) is not None:
                    print(
                        printable(
                            f"note: checkpoint {entry} was written by {writer}: a run of this "
                            "code would start over (the code that wrote it continues from it)"
                        ),
                        file=sys.stderr,
                    )
    return problems
