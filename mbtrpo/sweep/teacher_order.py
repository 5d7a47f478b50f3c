"""A sweep's runs ordered so that each teacher is trained once (:mod:`mbtrpo.run.teachers`).

Runs of one teacher id (the transfer variants of a seed, a planner and its transfer method)
compute the same teacher. The first run that needs it makes it and shares it in the store; the
others must start only once it has, or each would train the teacher again:

    first   one run per teacher id not yet in the store (the file's first that needs it), and
            the runs that share no teacher (``trpo``, ``checkpoints.enabled: false``)
    then    every other run, each after the run that makes its teacher

Runs whose teacher is in the store already, written by this code, go with the first; a teacher
file written by other code (a commit since it was made) counts as absent, so that its runs wait
for one maker rather than each making the teacher again. The worker-process executor
starts each later run as soon as its maker has ended (:attr:`TeacherOrder.after`); Ray Tune runs
the two parts one after the other. A maker that fails leaves no teacher: the runs after it each
make their own. Run ids and ``--only`` are untouched (this only orders the runs to do).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.results.storage import Location
from mbtrpo.run.teachers import made_by_this_code, shared_teacher_id, teachers_in_store


@dataclass
class TeacherOrder:
    """The runs to do, in the order they start, and what each waits for."""

    runs: list[ExperimentConfig] = field(default_factory=list)
    """The first part, then the later one."""
    after: list[int | None] = field(default_factory=list)
    """For each run, the index in :attr:`runs` of the run making its teacher (None: none)."""
    in_store: set[str] = field(default_factory=set)
    """Run ids of the runs whose teacher the store holds already."""
    made_by: dict[str, str] = field(default_factory=dict)
    """Run id -> the run id of the earlier run that makes its teacher (the later part)."""

    @property
    def first(self) -> list[ExperimentConfig]:
        return [run for run, maker in zip(self.runs, self.after, strict=True) if maker is None]

    @property
    def then(self) -> list[ExperimentConfig]:
        return [run for run, maker in zip(self.runs, self.after, strict=True) if maker is not None]


def order_by_teacher(todo: list[ExperimentConfig], store_root: Location) -> TeacherOrder:
    """``todo`` ordered by teacher (see the module's docstring); ``store_root``'s shared
    teachers are listed once, and the file of each that a run of ``todo`` would take is read
    to see whether this code wrote it (:func:`~mbtrpo.run.teachers.made_by_this_code`)."""
    listed = teachers_in_store(store_root)
    wanted = {(c.task, i) for c in todo if (i := shared_teacher_id(c)) is not None}
    present = {key for key in listed & wanted if made_by_this_code(store_root, *key)}
    makers: dict[tuple[str, str], ExperimentConfig] = {}
    first: list[ExperimentConfig] = []
    later: list[tuple[ExperimentConfig, tuple[str, str]]] = []
    order = TeacherOrder()
    for config in todo:
        shared_id = shared_teacher_id(config)
        if shared_id is None:
            first.append(config)
            continue
        key = (config.task, shared_id)
        if key in makers:
            later.append((config, key))
        elif key in present:
            order.in_store.add(config.run_id())
            first.append(config)
        else:
            makers[key] = config
            first.append(config)
    # Makers first: their teachers are what the later runs wait for.
    made = set(map(id, makers.values()))
    first = [c for c in first if id(c) in made] + [c for c in first if id(c) not in made]
    order.runs = first + [config for config, _ in later]
    index = {id(config): position for position, config in enumerate(first)}
    order.after = [None] * len(first) + [index[id(makers[key])] for _, key in later]
    order.made_by = {config.run_id(): makers[key].run_id() for config, key in later}
    return order
