"""``mbtrpo sweep``: one trial per experiment, in worker processes here or on Ray Tune.

``run_sweep`` runs a sweep's experiment configurations (expanded from its file by
:func:`~mbtrpo.sweep.files.load_sweep`) as trials (``cpus_per_trial`` CPUs each), on one of two
executors (:func:`choose_executor`):

- ``processes``, the default on one machine: a pool of plain worker processes
  (:mod:`mbtrpo.sweep.processes`); no Ray is started, which saves a 4-run sweep of a minute
  6-18 s on two cores (BENCHMARKS.md);
- ``ray``: Ray Tune trials, on a local Ray or a cluster (``--address``, or ``RAY_ADDRESS``,
  which ``ray job submit`` sets; :mod:`mbtrpo.sweep.ray_tune`); chosen by default when the sweep
  asks for a cluster, live tracking or GPUs.

Every trial writes its own rows through the result store, atomically and under a run id
derived from its configuration, so that on either executor:

- a trial whose worker process dies is retried (``max_failures``) and its rows are
  neither lost nor duplicated (nothing is written until a run is complete);
- a sweep whose driver was killed is finished by running it again with ``resume=True``: runs
  already in the store are not run again;
- a trial that fails for good is recorded in ``runs`` with status ``failed`` and its error,
  and the other trials go on.

``out`` may be a prefix on object storage (``s3://bucket/prefix``, :mod:`mbtrpo.results.storage`).
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass
from typing import Literal

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.errors import counted
from mbtrpo.results.check import open_for_writing
from mbtrpo.results.storage import ResultsError
from mbtrpo.results.store import ResultStore
from mbtrpo.sweep.errors import SweepError
from mbtrpo.sweep.files import Sweep
from mbtrpo.sweep.processes import run_in_processes, usable_cpus
from mbtrpo.sweep.ray_address import check_address
from mbtrpo.sweep.reports import SweepLines
from mbtrpo.sweep.teacher_order import TeacherOrder, order_by_teacher
from mbtrpo.sweep.tracking import tracking_problem

Executor = Literal["auto", "ray", "processes"]


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep did: its runs, those run now, those finished before, and how they ended."""

    total: int
    ran: int
    skipped: int
    ok: int
    failed: int
    claimed: int = 0
    """Runs that another live process (another sweep of them) was running, not yet finished."""


def run_status(store: ResultStore) -> dict[str, str]:
    """Each stored run's status (``ok`` or ``failed``), by run id."""
    runs = store.read("runs")
    return dict(zip(runs["run_id"], runs["status"], strict=True))


def plan(sweep: Sweep, store: ResultStore, resume: bool) -> list[ExperimentConfig]:
    """The configurations still to run; without ``resume`` the sweep must not have started,
    unless it is finished: then nothing is left and there is nothing to resume."""
    status = run_status(store)
    present = [config for config in sweep.configs if config.run_id() in status]
    todo = [config for config in sweep.configs if status.get(config.run_id()) != "ok"]
    if present and todo and not resume:
        raise SweepError(
            f"{store.root} already holds {len(present)} of this sweep's {len(sweep.configs)} runs; "
            "pass --resume to run the rest"
        )
    return todo


def run_sweep(
    sweep: Sweep,
    out: str,
    address: str | None = None,
    resume: bool = False,
    shared_storage: bool = False,
    executor: Executor = "auto",
) -> SweepOutcome:
    """Run every unfinished experiment of ``sweep``; rows go to ``out`` (a local path or an
    object-storage URI). ``executor``: see :func:`choose_executor`."""
    chosen = choose_executor(executor, sweep, address)
    if chosen == "ray":
        check_address(address, reach=False)  # its form now; whether it answers, when joined
    try:
        store = open_for_writing(out, absolute=True)
        out, location = str(store.root), store.root
    except ResultsError as error:
        raise SweepError(str(error)) from None
    problem = tracking_problem(
        list(sweep.tracking), sweep.mlflow_tracking_uri, str(out), location.remote
    )
    if problem is not None:
        raise SweepError(problem)
    todo = plan(sweep, store, resume)
    skipped = len(sweep.configs) - len(todo)
    # Each teacher trained once: the run that makes it first, those that take it after.
    order = order_by_teacher(todo, store.root)
    lines = SweepLines(len(todo))
    # The store's shared lock while the sweep writes (no `--repair` meanwhile): from its first
    # write, once every check has passed (a refused sweep writes nothing).
    try:
        if chosen == "processes":
            failures = _run_here(sweep, order, store, out, lines)
        else:
            failures = _run_on_ray(sweep, order, store, out, address, shared_storage, lines)
        with store.writing() if failures else contextlib.nullcontext():
            for config, why in failures:
                if not store.is_finished(config.task, config.method, config.run_id()):
                    from mbtrpo.run import record_failure  # torch, as reading a teacher does

                    record_failure(config, store, why)
    except ResultsError as error:  # a repair holds the store
        raise SweepError(str(error)) from None
    status = run_status(store)
    mine = [status[config.run_id()] for config in sweep.configs if config.run_id() in status]
    ok = mine.count("ok")
    elsewhere = sum(c.run_id() in lines.claimed and c.run_id() not in status for c in todo)
    return SweepOutcome(len(sweep.configs), len(todo), skipped, ok, len(mine) - ok, elsewhere)


def choose_executor(
    requested: Executor, sweep: Sweep, address: str | None
) -> Literal["ray", "processes"]:
    """``ray`` or ``processes``: where a sweep's trials run.

    ``processes`` (:mod:`mbtrpo.sweep.processes`): a pool of plain worker processes on this
    machine, one run per ``cpus_per_trial`` CPUs; no Ray is started. ``ray``: Ray Tune trials,
    on a local Ray or the cluster at ``address`` (or ``RAY_ADDRESS``, which ``ray job submit``
    sets). ``auto`` is ``processes`` unless the sweep needs Ray: a cluster to join, live
    ``tracking`` (Tune's callbacks) or ``gpus_per_trial`` (Ray gives each trial its GPUs).
    Raises :class:`SweepError` for ``processes`` with any of these.
    """
    address = address or os.environ.get("RAY_ADDRESS")
    needs_ray = []
    if address:
        needs_ray.append(f"the Ray cluster at {address} (--address or RAY_ADDRESS)")
    if sweep.tracking:
        needs_ray.append(f"tracking: {', '.join(sweep.tracking)} (Ray Tune's callbacks)")
    if sweep.gpus_per_trial > 0:
        needs_ray.append(f"gpus_per_trial {sweep.gpus_per_trial:g} (Ray assigns the GPUs)")
    if requested == "processes" and needs_ray:
        raise SweepError(f"--executor processes cannot run {needs_ray[0]}; use --executor ray")
    if requested == "ray" or (requested == "auto" and needs_ray):
        return "ray"
    return "processes"


Failures = list[tuple[ExperimentConfig, str]]
"""Runs whose trial gave up for good, with why: recorded as ``failed`` unless finished."""


def _run_here(
    sweep: Sweep, order: TeacherOrder, store: ResultStore, out: str, lines: SweepLines
) -> Failures:
    """Run ``order``'s runs in worker processes on this machine, as many at a time as a local
    Ray would; a run whose teacher another run makes starts once that run has ended."""
    todo = order.runs
    cores = usable_cpus()
    if todo and sweep.cpus_per_trial > cores:
        raise SweepError(
            f"cpus_per_trial {sweep.cpus_per_trial:g}: this machine has {cores} CPUs; "
            "no run could start"
        )
    workers = min(len(todo), max(1, int(cores // sweep.cpus_per_trial)))
    _announce(
        sweep,
        order,
        f"in {workers} worker processes here (no Ray)" if todo else "(nothing to start)",
        out,
    )
    if not todo:
        return []
    # What a Ray trial of cpus_per_trial CPUs and no GPU gets: that many OpenMP threads (unless
    # set), and no GPU in sight (device auto is then the CPU, as on Ray).
    threads = str(max(1, int(sweep.cpus_per_trial)))
    env = {"OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", threads)}
    env["CUDA_VISIBLE_DEVICES"] = ""
    with store.writing():  # the format marker first, then the store's shared lock
        gave_up = run_in_processes(
            todo,
            sweep.imports,
            out,
            workers,
            sweep.max_failures,
            env,
            lines,
            order.after,
        )
    return [(failure.config, failure.why) for failure in gave_up]


def _run_on_ray(
    sweep: Sweep,
    order: TeacherOrder,
    store: ResultStore,
    out: str,
    address: str | None,
    shared_storage: bool,
    lines: SweepLines,
) -> Failures:
    """Run ``order``'s runs as Ray Tune trials, on a local Ray or the cluster at ``address``:
    first the runs that make their teachers (and those that need none), then the rest."""
    from mbtrpo.sweep import ray_tune

    todo = order.runs

    # A resume with nothing left to run starts no Ray (20-40 s of start-up and shut-down here).
    where = (
        ray_tune.connect(address, sweep.cpus_per_trial, sweep.gpus_per_trial)
        if todo
        else "not started: nothing to run"
    )
    if todo:
        ray_tune.check_storage(out, local=where == "local" or shared_storage)
        ray_tune.check_resources(sweep.cpus_per_trial, sweep.gpus_per_trial, local=where == "local")
        ray_tune.check_session_folders()
    _announce(sweep, order, f"on Ray ({where})", out)
    if not todo:
        return []
    reuse = ray_tune.one_node(where)
    with store.writing():  # the format marker before Tune writes its state under out/_tune
        failures = ray_tune.fit(sweep, order.first, store, out, reuse, lines) if order.first else []
        # Then the runs whose teachers those made, unless Tune returned with some of those
        # neither finished nor failed (a Ctrl-C: the sweep stops there).
        ended = set(run_status(store)) | {config.run_id() for config, _ in failures}
        if order.then and all(config.run_id() in ended for config in order.first):
            then = ray_tune.fit(sweep, order.then, store, out, reuse, lines, "-shared-teachers")
            failures += then
    if where == "local":
        import ray

        # Now rather than at exit: Ray's exit hook first sleeps 0.5 s for log lines that
        # this driver does not print (log_to_driver=False).
        ray.shutdown()
    return failures


def _announce(sweep: Sweep, order: TeacherOrder, where: str, out: str) -> None:
    """The sweep's first line: its runs, those finished, those to run ``where``, and ``out``;
    then how many of them take their teacher from another run or from the store. Before it
    (every refusal has come), the settings of the file that no method of theirs reads."""
    for line in sweep.unread:
        print(f"warning: {line}", file=sys.stderr, flush=True)
    todo = order.runs
    print(
        f"sweep {sweep.name}: {sweep.runs_text()}, {len(sweep.configs) - len(todo)} "
        f"already finished, {len(todo)} to run {where}; results in {out}",
        flush=True,
    )
    if order.made_by or order.in_store:
        makers = len(set(order.made_by.values()))
        print(
            f"shared teachers: {counted(len(order.made_by), 'run')} take the teacher that "
            f"one of {counted(makers, 'earlier run')} makes, {len(order.in_store)} one in the "
            "store",
            flush=True,
        )


def print_closing_table(store_root: str, outcome: SweepOutcome) -> None:
    """The closing table: every variant's headline numbers, then the counts."""
    from mbtrpo.report.summary import format_summary, summary_table

    print(format_summary(summary_table(ResultStore(store_root))))
    # The ok count includes the runs finished before this sweep: say how many, so that the
    # numbers add up to the sweep's runs.
    elsewhere = f", {outcome.claimed} being run by another process" if outcome.claimed else ""
    print(
        f"{outcome.ok} ok, {outcome.failed} failed{elsewhere}, of {counted(outcome.total, 'run')} "
        f"({outcome.skipped} of them finished before this sweep); results in {store_root}",
        file=sys.stdout,
        flush=True,
    )
