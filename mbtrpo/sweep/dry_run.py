"""``mbtrpo sweep --dry-run``: what a sweep would run and its CPU time; writes nothing, starts
no Ray. The estimate's rates come from the runs already in the store
(:mod:`mbtrpo.sweep.estimate`); a run that will take its teacher from the store (one there, or
one an earlier run of the sweep makes: :mod:`mbtrpo.sweep.teacher_order`) is priced without it
and says so."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

import gymnasium as gym

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.errors import printable
from mbtrpo.results.check import verify_store
from mbtrpo.results.store import ResultStore
from mbtrpo.sweep.estimate import TransferSizes, estimate_seconds, rates_from, settings_key
from mbtrpo.sweep.files import Sweep
from mbtrpo.sweep.processes import usable_cpus
from mbtrpo.sweep.run import run_status
from mbtrpo.sweep.teacher_order import order_by_teacher
from mbtrpo.tasks.base import Task


def print_dry_run(sweep: Sweep, out: str, resume: bool) -> None:
    """Print each run of ``sweep`` as finished or to run (with its estimate), the rates used and
    the total; raises :class:`~mbtrpo.results.storage.ResultsError` for an unusable ``out``."""
    from mbtrpo.tasks import make_task

    store = ResultStore.open(out)  # probes --out as the sweep would; writes nothing
    verify_store(store.root)
    for line in sweep.unread:  # settings that no method of theirs reads
        print(f"warning: {line}", file=sys.stderr)
    runs = store.read("runs")
    status = run_status(store)
    run_ids = [config.run_id() for config in sweep.configs]
    present = sum(run_id in status for run_id in run_ids)
    pretrain = {task: make_task(task).pretrain_samples for task in {c.task for c in sweep.configs}}
    sizes = transfer_sizes([c for c in sweep.configs if status.get(c.run_id()) != "ok"])
    rates = rates_from(runs, pretrain)
    # The teachers the runs to do share: in the store already, or made by an earlier run.
    order = order_by_teacher(
        [c for c, run_id in zip(sweep.configs, run_ids, strict=True) if status.get(run_id) != "ok"],
        store.root,
    )
    # Runs that differ in the seed alone have the same estimate: computed once per settings.
    estimates: dict[tuple[str, bool], tuple[float, list[str]]] = {}
    total, longest, sources, rows, to_run = 0.0, 0.0, set(), [], 0
    for config, run_id in zip(sweep.configs, run_ids, strict=True):
        done = status.get(run_id) == "ok"
        seconds = 0.0
        shared = ""
        if run_id in order.made_by:
            shared = f", teacher shared with {order.made_by[run_id]}"
        elif run_id in order.in_store:
            shared = ", teacher in the store"
        if not done:
            key = (settings_key(config), bool(shared))
            if key not in estimates:
                estimates[key] = estimate_seconds(
                    config,
                    rates,
                    pretrain[config.task],
                    teacher_shared=bool(shared),
                    transfer_sizes=sizes.get(_task_key(config)),
                )
            seconds, used = estimates[key]
            sources |= set(used)
            to_run += 1
        total += seconds
        longest = max(longest, seconds)
        state = "finished" if done else f"to run, ~{seconds / 60:.1f} CPU-min{shared}"
        rows.append(
            printable(f"  {config.task}/{config.method}/seed{config.seed} ({run_id}): {state}")
        )
    print(f"sweep {sweep.name}: {sweep.runs_text()}; results in {store.root}")
    if present and not resume:
        print(f"note: {store.root} already holds {present} of them: the sweep needs --resume")
    print("\n".join(rows))
    for source in sorted(sources):
        print(f"  rate: {source}")
    cores = usable_cpus()
    # As the sweep would start them: no more workers than runs (nor than fit on the cores).
    slots = max(1, min(to_run, int(cores // sweep.cpus_per_trial)))
    if sweep.cpus_per_trial > cores:  # a dry run may be for a cluster: said, not refused
        print(
            f"note: cpus_per_trial {sweep.cpus_per_trial:g}: this machine has {cores} CPUs, so "
            "no run could start here; on a cluster (--address) a node must have that many"
        )
    # The CPU time spread over the cores in use, but never less than the longest run: a run
    # cannot be split, so a sweep of one long run and short ones lasts that run.
    hours = max(total / min(cores, slots * sweep.cpus_per_trial), longest) / 3600
    print(
        f"estimate: {total / 3600:.1f} CPU-hours, about {hours:.1f} h here "
        f"({slots} trial{'s' if slots != 1 else ''} at a time on {cores} cores); "
        "rough: see mbtrpo/sweep/estimate.py"
    )


def _task_key(config: ExperimentConfig) -> str:
    return json.dumps([config.task, config.task_options], sort_keys=True)


def transfer_sizes(configs: Sequence[ExperimentConfig]) -> dict[str, TransferSizes]:
    """Per task and options of the transfer runs in ``configs``: the task's default of
    transferred samples and its episode limit (:func:`episode_limit`: no environment made)."""
    from mbtrpo.tasks import make_task

    sizes = {}
    for config in configs:
        key = _task_key(config)
        if key in sizes or not config.method_record.transfers:
            continue
        task = make_task(config.task, config.task_options)
        sizes[key] = TransferSizes(task.transfer_samples, episode_limit(task))
    return sizes


def episode_limit(task: Task) -> int | None:
    """The task's episode limit in steps, without making its environment (a dry run may be for
    a cluster whose simulator this machine lacks): an environment argument that carries its
    own ``max_episode_steps`` (Pothole's layout), else the task's :attr:`~Task.episode_steps`,
    else the registered limit; None if none says."""
    for value in task.env_kwargs.values():
        limit = getattr(value, "max_episode_steps", None)
        if isinstance(limit, int) and not isinstance(limit, bool):
            return limit
    if task.episode_steps is not None:
        return task.episode_steps
    try:
        registered = gym.spec(task.env_id).max_episode_steps
    except Exception:  # gymnasium's NameNotFound and the like: left unpriced, not refused
        return None
    return registered if isinstance(registered, int) else None
