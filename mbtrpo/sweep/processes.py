"""A sweep's runs in a pool of plain worker processes on this machine: no Ray, no Tune.

``mbtrpo sweep`` runs here when it runs on one machine (no ``--address``, no ``RAY_ADDRESS``)
and needs neither live tracking nor GPUs (:func:`mbtrpo.sweep.run.choose_executor`). A local Ray
costs a sweep about 7 s of start-up and 12-33 CPU-seconds in its own processes and threads
(BENCHMARKS.md); this pool costs what the runs cost plus each worker's Python and torch imports
(a sweep's first run starts about 1 s after launch).

It keeps the guarantees of the Ray path, because they live in the result store, not in Ray:

- each worker is a fresh ``spawn`` process that runs one run at a time and then the next one
  it is given (as Tune's ``reuse_actors``); every run seeds itself and rebuilds its state, so
  the rows are those of the run alone;
- a run's rows are written whole once it is finished, so a worker that dies mid-run (killed,
  out of memory) leaves nothing, and the run is given to a new worker, up to ``max_failures``
  times; a run whose worker keeps dying is recorded ``failed`` with why;
- a driver that dies takes its workers with it (each one exits when its parent is gone), so
  ``--resume`` finds only finished runs.

A run may wait for another: one whose teacher an earlier run of the sweep makes starts once that
run has ended (:mod:`mbtrpo.sweep.teacher_order`), and takes the teacher from the store.

The driver and a worker speak over one pipe each. Driver to worker: ``(index, config JSON)``,
or ``None`` to stop. Worker to driver: ``(kind, index, payload)``, kind ``started``,
``report`` (a :mod:`mbtrpo.sweep.reports` dict), ``done`` (its last report) or ``error`` (the
trial could not run: an exception outside the run itself, one line).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.errors import error_line
from mbtrpo.sweep.reports import Report, SweepLines
from mbtrpo.sweep.trial import run_sweep_trial


@dataclass
class _Worker:
    process: BaseProcess
    conn: Connection
    job: int | None = None
    """The index (into the runs to do) of the run it is running, None when idle."""
    stopping: bool = False
    """Told to stop (nothing left to run)."""


@dataclass(frozen=True)
class GaveUp:
    """A run the pool stopped retrying, and why (for its ``failed`` row)."""

    config: ExperimentConfig
    why: str


def usable_cpus() -> int:
    """The CPUs this process may use: its affinity mask, capped by a cgroup v2 CPU quota (a
    container's ``--cpus``; ``os.cpu_count()`` counts the host's), at least 1."""
    try:
        count = len(os.sched_getaffinity(0))
    except AttributeError:  # macOS has no affinity masks
        count = os.cpu_count() or 1
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()
        if quota != "max":
            count = min(count, int(quota) // int(period))
    except (OSError, ValueError):  # no cgroup v2 quota here
        pass
    return max(1, count)


def run_in_processes(
    todo: list[ExperimentConfig],
    imports: list[str],
    out: str,
    workers: int,
    max_failures: int,
    worker_env: dict[str, str],
    lines: SweepLines,
    after: list[int | None] | None = None,
) -> list[GaveUp]:
    """Run ``todo`` in up to ``workers`` worker processes; returns the runs given up on.

    Args:
        todo: the runs, started in this order (a run that must wait, later).
        imports: modules or files that register the sweep's tasks, imported by every worker.
        out: the result store (a path or an object-storage URI) every worker writes to.
        workers: how many runs at a time.
        max_failures: how many times a run is retried after its trial failed (its worker died
            or raised outside the run).
        worker_env: variables each worker starts with (threads, visible GPUs): in its
            environment from the start, before numpy or torch size their thread pools.
        lines: the live view, a line per trial event.
        after: for each run, the index of the run that must have ended before it starts (the
            run making its teacher: :mod:`mbtrpo.sweep.teacher_order`), or None.
    """
    pool = _Pool(todo, imports, out, max_failures, worker_env, lines, after)
    try:
        pool.run(workers)
    finally:
        pool.stop()
    return pool.gave_up


class _Pool:
    def __init__(
        self,
        todo: list[ExperimentConfig],
        imports: list[str],
        out: str,
        max_failures: int,
        worker_env: dict[str, str],
        lines: SweepLines,
        after: list[int | None] | None = None,
    ) -> None:
        self.todo = todo
        self.after = list(after) if after is not None else [None] * len(todo)
        self.ended: set[int] = set()
        """Runs done or given up on: those waiting for them may start."""
        self.imports = imports
        self.out = out
        self.max_failures = max_failures
        self.worker_env = worker_env
        self.lines = lines
        self.pending = deque(range(len(todo)))
        self.failures = [0] * len(todo)
        self.workers: list[_Worker] = []
        self.gave_up: list[GaveUp] = []
        # spawn, not fork: a fresh interpreter per worker, as on Ray (fork would copy the
        # driver's threads and locks), the same on Linux and macOS.
        self.context = multiprocessing.get_context("spawn")

    def run(self, slots: int) -> None:
        while self.pending or self.workers:
            for worker in self.workers:  # idle ones that waited for a run to end
                if worker.job is None and not worker.stopping and worker.process.is_alive():
                    self._feed(worker)
            while len(self.workers) < slots and (index := self._next()) is not None:
                worker = self._start()
                self._give(worker, index)
            if self.pending and all(worker.job is None for worker in self.workers):
                # Every run left waits for one that is not under way (cannot happen: a run
                # waits for one started before it): none waits any longer.
                self.after = [None] * len(self.todo)
                continue
            ready = set(
                wait([w.conn for w in self.workers] + [w.process.sentinel for w in self.workers])
            )
            for worker in list(self.workers):
                if worker.conn in ready or worker.process.sentinel in ready:
                    self._serve(worker)

    def _next(self) -> int | None:
        """Take the first pending run that waits for nothing still to end (None: none)."""
        for index in self.pending:
            waits_for = self.after[index]
            if waits_for is None or waits_for in self.ended:
                self.pending.remove(index)
                return index
        return None

    def _start(self) -> _Worker:
        ours, theirs = self.context.Pipe()
        process = self.context.Process(
            target=work,
            args=(theirs, self.imports, self.out, os.getpid()),
            name="mbtrpo-sweep-worker",
        )
        # The worker's environment is copied from ours when it starts, and with it a blocked
        # Ctrl-C: the terminal's SIGINT reaches the whole process group, and what happens to
        # the workers is the driver's to decide (it kills them; their runs write nothing).
        # Blocked rather than ignored here, so that a Ctrl-C meanwhile still reaches the driver.
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        saved = {name: os.environ.get(name) for name in self.worker_env}
        os.environ.update(self.worker_env)
        try:
            process.start()
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        theirs.close()  # the worker's end lives in the worker alone: its death ends our reads
        worker = _Worker(process, ours)
        self.workers.append(worker)
        return worker

    def _give(self, worker: _Worker, index: int) -> None:
        worker.job = index
        _send(worker, (index, self.todo[index].model_dump_json()))

    def _serve(self, worker: _Worker) -> None:
        """Read everything ``worker`` sent; retire it if it has exited (or closed its end),
        else give it the next run if it is idle."""
        closed = False
        while not closed and worker.conn.poll():
            try:
                kind, index, payload = worker.conn.recv()
            except (EOFError, OSError):
                closed = True
                break
            self._handle(worker, kind, index, payload)
        if closed or not worker.process.is_alive():
            self._retire(worker)
        elif worker.job is None and not worker.stopping:
            # Only now, once it is known to be alive: a worker that died right after its
            # last run is not charged with a run it never received.
            self._feed(worker)

    def _feed(self, worker: _Worker) -> None:
        """Give idle ``worker`` the next run that may start; stop it when none is left (one
        that waits for a run to end keeps it idle until then)."""
        index = self._next()
        if index is not None:
            self._give(worker, index)
        elif not self.pending:
            worker.stopping = True
            _send(worker, None)  # nothing left: it exits, and is retired then

    def _retire(self, worker: _Worker) -> None:
        worker.process.join(timeout=10)
        if worker.process.is_alive():  # closed its end but lives on: end it
            worker.process.kill()
            worker.process.join()
        worker.conn.close()
        self.workers.remove(worker)
        if worker.job is not None:
            self._failed(worker.job, f"worker died, exit code {worker.process.exitcode}")

    def _handle(self, worker: _Worker, kind: str, index: int, payload: Any) -> None:
        config = self.todo[index]
        if kind == "started":
            self.lines.started(config)
        elif kind == "report":
            self.lines.reported(config, payload)
        elif kind == "done":
            worker.job = None
            self.ended.add(index)
            self.lines.completed(config, payload)
        elif kind == "error":
            worker.job = None
            self._failed(index, payload)

    def _failed(self, index: int, why: str) -> None:
        """The trial of run ``index`` failed, ``why`` in one line: retry it or give it up. (A
        run that raises is not a failed trial: the run records itself ``failed``.)"""
        config = self.todo[index]
        self.failures[index] += 1
        if self.failures[index] <= self.max_failures:
            self.lines.retrying(config, why)
            self.pending.appendleft(index)
        else:
            self.lines.gave_up(config, why)
            self.gave_up.append(GaveUp(config, f"trial failed for good: {why}"))
            self.ended.add(index)

    def stop(self) -> None:
        """End every worker still running (an interrupted sweep): their runs write nothing."""
        for worker in self.workers:
            if worker.process.is_alive():
                worker.process.kill()
        for worker in self.workers:
            worker.process.join()
            worker.conn.close()
        self.workers.clear()


def _send(worker: _Worker, message: tuple[int, str] | None) -> None:
    """Send to a worker; one that has just died is retired (and its run retried) by _serve,
    once its process's sentinel is ready."""
    with contextlib.suppress(OSError):
        worker.conn.send(message)


def work(conn: Connection, imports: list[str], out: str, driver: int) -> None:
    """A worker process: run each run it is given, reporting down ``conn``, until told to stop;
    ``driver``: the process id of the driver that started it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's (blocked until now)
    threading.Thread(target=_exit_when_orphaned, args=(driver,), daemon=True).start()

    def send(message: tuple[str, int, Any]) -> None:
        try:
            conn.send(message)
        except OSError:  # the driver is gone: stop now, before this run writes anything
            os._exit(1)

    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        index, config_json = job
        send(("started", index, None))
        send(_run_one(index, config_json, imports, out, send))


def _run_one(
    index: int,
    config_json: str,
    imports: list[str],
    out: str,
    send: Callable[[tuple[str, int, Any]], None],
) -> tuple[str, int, Any]:
    """Run run ``index`` in this worker, sending its reports; returns the last message."""

    def report(report: Report) -> None:
        send(("report", index, report))

    try:
        return ("done", index, run_sweep_trial(imports, config_json, out, report))
    except Exception as error:  # the run itself records its own errors; this is the rest
        return ("error", index, error_line(error, last=True, typed=True, limit=500))


def _exit_when_orphaned(driver: int) -> None:
    """Exit the worker, writing nothing more, once the driver that started it has died (the
    worker is then another process's child; a driver that died before this thread started is
    caught too)."""
    while os.getppid() == driver:
        time.sleep(0.5)
    os._exit(1)
