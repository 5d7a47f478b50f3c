"""Sweeps: one trial per experiment, in worker processes on this machine or on Ray Tune.

``run_sweep`` expands a sweep file into experiment configurations and runs each as a trial
(``cpus_per_trial`` CPUs each), on one of two executors (:func:`choose_executor`):

- ``processes``, the default on one machine: a pool of plain worker processes
  (:mod:`mbtrpo.process_sweep`); no Ray is started, which saves a 4-run sweep of a minute
  6-18 s on two cores (BENCHMARKS.md);
- ``ray``: Ray Tune trials, on a local Ray or a cluster (``--address``, or ``RAY_ADDRESS``,
  which ``ray job submit`` sets); chosen by default when the sweep asks for a cluster, live
  tracking or GPUs.

Every trial writes its own rows through the result store, atomically and under a run id
derived from its configuration, so that on either executor:

- a trial whose worker process dies is retried (``max_failures``) and its rows are
  neither lost nor duplicated (nothing is written until a run is complete);
- a sweep whose driver was killed is finished by running it again with ``resume=True``: runs
  already in the store are not run again;
- a trial that fails for good is recorded in ``runs`` with status ``failed`` and its error,
  and the other trials go on.

A local Ray (``--executor ray``, no address) starts with all this machine's cores and no
dashboard, every socket of it on 127.0.0.1; the results are the same in content either way.

``out`` may be a prefix on object storage (``s3://bucket/prefix``, :mod:`mbtrpo.storage`). Ray
Tune's own state (``storage_path``) then lives on the same URI, under ``out/_tune``, through
the same filesystem: every node reaches it, as they reach the results, so a multi-node
cluster needs no shared mount. Every node needs the credentials and endpoint in its
environment (``AWS_*`` variables or ``~/.aws``); they are never passed in a trial's parameters.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from mbtrpo.config import ExperimentConfig
from mbtrpo.process_sweep import run_in_processes
from mbtrpo.results import ResultsError, ResultStore
from mbtrpo.storage import Location, is_remote
from mbtrpo.store_check import verify_store
from mbtrpo.sweep_file import Sweep
from mbtrpo.sweep_reports import SweepLines
from mbtrpo.tracking import mlflow_store_problem, tune_callbacks
from mbtrpo.trial import run_sweep_trial

Executor = Literal["auto", "ray", "processes"]


class SweepError(ValueError):
    """A sweep that cannot start (bad storage, results of it already present, ...); one line."""


def is_uri(path: str) -> bool:
    """Whether ``path`` names a remote filesystem (``s3://...``) rather than a local path."""
    return is_remote(path)


def connect(address: str | None) -> str:
    """Start or join Ray; returns ``"local"`` or the cluster address joined."""
    import ray

    address = address or os.environ.get("RAY_ADDRESS")
    if ray.is_initialized():
        return address or "local"
    if address:
        if _is_loopback_address(address):
            # Cluster mode would replace 127.0.0.1 by the outward address, where a head that
            # listens on loopback only (one started in single-machine mode) is not reached.
            _single_machine_mode()
        ray.init(address=address, log_to_driver=False)
        return address
    # address="local": always a Ray of our own, never another one running on this machine.
    _single_machine_mode()
    ray.init(
        address="local",
        num_cpus=usable_cpus(),
        include_dashboard=False,
        log_to_driver=False,
    )
    node_ip = ray.util.get_node_ip_address()  # type: ignore[no-untyped-call]
    if node_ip != LOOPBACK:
        print(
            f"warning: the local Ray's node address is {node_ip}, not {LOOPBACK}: its servers "
            "listen on every interface; keep this machine's firewall closed to Ray's ports",
            flush=True,
        )
    return "local"


LOOPBACK = "127.0.0.1"

# Ray's switch between its single-machine mode (the default on macOS and Windows) and cluster
# mode (the default on Linux).
SINGLE_MACHINE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def _is_loopback_address(address: str) -> bool:
    """Whether a Ray address ``HOST:PORT`` names this machine's loopback (not ``ray://``)."""
    if "://" in address:
        return False
    host = address.rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _single_machine_mode() -> None:
    """Make the local Ray about to start listen on 127.0.0.1 only, every one of its servers.

    Ray's servers bind loopback alone exactly when the node address they are given is
    ``127.0.0.1`` (GCS, raylet, object manager and core workers compare it in C++; the
    dashboard agent, runtime-env agent and metrics exporters test ``is_localhost``), and all
    interfaces otherwise. In cluster mode Ray replaces a loopback node address by the
    machine's outward one (``ray._private.services.resolve_ip_for_localhost``, even for
    ``ray.init(_node_ip_address="127.0.0.1")``); in single-machine mode its node address is
    ``127.0.0.1``. Ray reads the switch from the environment when it is first imported, and the
    processes it starts inherit the environment: both are set.
    """
    os.environ[SINGLE_MACHINE_ENV] = "0"
    from ray._private import ray_constants

    ray_constants.ENABLE_RAY_CLUSTER = False  # read at import: Ray may be imported already


def check_resources(cpus_per_trial: float, gpus_per_trial: float, local: bool = True) -> None:
    """Refuse a trial size that no node of a local Ray can hold (Tune would wait forever).

    On a cluster (``local`` false) it is a warning line instead: an autoscaler may still add
    a node that holds it.
    """
    import ray

    nodes: list[dict[str, Any]] = ray.nodes()  # type: ignore[no-untyped-call]
    alive = [node.get("Resources", {}) for node in nodes if node.get("Alive")]
    most_cpus = max((float(r.get("CPU", 0)) for r in alive), default=0.0)
    most_gpus = max((float(r.get("GPU", 0)) for r in alive), default=0.0)
    problems = []
    if cpus_per_trial > most_cpus:
        problems.append(
            f"cpus_per_trial {cpus_per_trial:g}: no node has that many CPUs (most: "
            f"{most_cpus:g}); trials would wait forever"
        )
    if gpus_per_trial > most_gpus:
        problems.append(
            f"gpus_per_trial {gpus_per_trial:g}: no node has that many GPUs (most: "
            f"{most_gpus:g}); trials would wait forever"
        )
    if problems and local:
        raise SweepError(problems[0])
    for problem in problems:
        print(f"warning: {problem}, unless the cluster's autoscaler adds such a node", flush=True)


def check_storage(out: str, local: bool) -> None:
    """Refuse a head-local results path when trials may run on other machines."""
    if local or is_uri(out):
        return
    import ray

    nodes: list[dict[str, Any]] = ray.nodes()  # type: ignore[no-untyped-call]
    # Nodes, not hosts: two nodes on one machine may still run in separate containers.
    alive = [node for node in nodes if node.get("Alive")]
    if len(alive) > 1:
        raise SweepError(
            f"--out {out} is a local path but the cluster has {len(alive)} nodes: trials on other "
            "nodes would write where the head cannot read; use storage every node reaches "
            "(a shared mount, given with --shared-storage)"
        )


def _trial(params: dict[str, Any]) -> None:
    """One Tune trial: one experiment, its rows written through the result store."""
    from ray import tune

    tune.report(run_sweep_trial(params["imports"], params["config"], params["out"], tune.report))


def _trial_name(trial: Any) -> str:
    """``task/method/seedN`` (and the run id): what a tracker shows for the trial."""
    config = ExperimentConfig.model_validate_json(trial.config["config"])
    return f"{config.task}/{config.method}/seed{config.seed}/{config.run_id()}"


def _progress_callback(total: int) -> Any:
    """A Tune callback printing one line per trial event (the live view): start, every teacher
    epoch and learner evaluation, retry, end."""
    from ray import tune

    lines = SweepLines(total)

    def config_of(trial: Any) -> ExperimentConfig:
        return ExperimentConfig.model_validate_json(trial.config["config"])

    class Lines(tune.Callback):
        def on_trial_start(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            lines.started(config_of(trial))

        def on_trial_result(
            self, iteration: int, trials: list[Any], trial: Any, result: dict[str, Any], **info: Any
        ) -> None:
            lines.reported(config_of(trial), result)

        def on_trial_recover(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            lines.retrying(config_of(trial))

        def on_trial_complete(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            lines.completed(config_of(trial), trial.last_result or {})

        def on_trial_error(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            lines.gave_up(config_of(trial))

    return Lines()


@dataclass(frozen=True)
class SweepOutcome:
    total: int
    ran: int
    skipped: int
    ok: int
    failed: int


def plan(sweep: Sweep, store: ResultStore, resume: bool) -> list[ExperimentConfig]:
    """The configurations still to run; without ``resume`` the sweep must not have started."""
    runs = store.read("runs")
    status = dict(zip(runs["run_id"], runs["status"], strict=True))
    present = [config for config in sweep.configs if config.run_id() in status]
    if present and not resume:
        raise SweepError(
            f"{store.root} already holds {len(present)} of this sweep's {len(sweep.configs)} runs; "
            "pass --resume to run the rest"
        )
    return [config for config in sweep.configs if status.get(config.run_id()) != "ok"]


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
    try:
        location = Location.of(out)
        out = str(location if location.remote else location.path.resolve())
        store = ResultStore.open(out)
        verify_store(store.root)
    except ResultsError as error:
        raise SweepError(str(error)) from None
    problem = mlflow_store_problem(
        list(sweep.tracking), sweep.mlflow_tracking_uri, str(out), location.remote
    )
    if problem is not None:
        raise SweepError(problem)
    todo = plan(sweep, store, resume)
    skipped = len(sweep.configs) - len(todo)
    if chosen == "processes":
        _run_here(sweep, todo, store, out)
    else:
        _run_on_ray(sweep, todo, store, out, address, shared_storage)
    runs = store.read("runs")
    ids = {config.run_id() for config in sweep.configs}
    mine = runs[runs["run_id"].isin(ids)]
    ok = int((mine["status"] == "ok").sum())
    return SweepOutcome(len(sweep.configs), len(todo), skipped, ok, len(mine) - ok)


def choose_executor(
    requested: Executor, sweep: Sweep, address: str | None
) -> Literal["ray", "processes"]:
    """``ray`` or ``processes``: where a sweep's trials run.

    ``processes`` (:mod:`mbtrpo.process_sweep`): a pool of plain worker processes on this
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


def _run_here(sweep: Sweep, todo: list[ExperimentConfig], store: ResultStore, out: str) -> None:
    """Run ``todo`` in worker processes on this machine, as many at a time as a local Ray would."""
    cores = usable_cpus()
    if todo and sweep.cpus_per_trial > cores:
        raise SweepError(
            f"cpus_per_trial {sweep.cpus_per_trial:g}: this machine has {cores} CPUs; "
            "no run could start"
        )
    workers = min(len(todo), max(1, int(cores // sweep.cpus_per_trial)))
    _announce(
        sweep,
        todo,
        f"in {workers} worker processes here (no Ray)" if todo else "(nothing to start)",
        out,
    )
    if not todo:
        return
    store.initialise()
    # What a Ray trial of cpus_per_trial CPUs and no GPU gets: that many OpenMP threads (unless
    # set), and no GPU in sight (device auto is then the CPU, as on Ray).
    threads = str(max(1, int(sweep.cpus_per_trial)))
    env = {"OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", threads)}
    env["CUDA_VISIBLE_DEVICES"] = ""
    gave_up = run_in_processes(
        todo, sweep.imports, out, workers, sweep.max_failures, env, SweepLines(len(todo))
    )
    for failure in gave_up:
        config = failure.config
        if not store.is_finished(config.task, config.method, config.run_id()):
            from mbtrpo.pipeline import record_failure  # torch: the driver imports it only here

            record_failure(config, store, failure.why)


def _announce(sweep: Sweep, todo: list[ExperimentConfig], where: str, out: str) -> None:
    """The sweep's first line: its runs, those finished, those to run ``where``, and ``out``."""
    print(
        f"sweep {sweep.name}: {len(sweep.configs)} runs, {len(sweep.configs) - len(todo)} "
        f"already finished, {len(todo)} to run {where}; results in {out}",
        flush=True,
    )


def _run_on_ray(
    sweep: Sweep,
    todo: list[ExperimentConfig],
    store: ResultStore,
    out: str,
    address: str | None,
    shared_storage: bool,
) -> None:
    """Run ``todo`` as Ray Tune trials, on a local Ray or the cluster at ``address``."""
    # A resume with nothing left to run starts no Ray (20-40 s of start-up and shut-down here).
    where = connect(address) if todo else "not started: nothing to run"
    if todo:
        check_storage(out, local=where == "local" or shared_storage)
        check_resources(sweep.cpus_per_trial, sweep.gpus_per_trial, local=where == "local")
    _announce(sweep, todo, f"on Ray ({where})", out)
    if not todo:
        return
    store.initialise()  # before Tune writes its state under out/_tune
    _fit(sweep, todo, store, out, reuse_workers=_one_node(where))
    if where == "local":
        import ray

        # Now rather than at exit: Ray's exit hook first sleeps 0.5 s for log lines that
        # this driver does not print (log_to_driver=False).
        ray.shutdown()


def _one_node(where: str) -> bool:
    """Whether every trial runs on this one machine: a local Ray, or a head on loopback (one
    kept up between sweeps) that no other node has joined."""
    if where == "local":
        return True
    if not _is_loopback_address(where):
        return False
    import ray

    nodes: list[dict[str, Any]] = ray.nodes()  # type: ignore[no-untyped-call]
    return sum(1 for node in nodes if node.get("Alive")) == 1


def _fit(
    sweep: Sweep, todo: list[ExperimentConfig], store: ResultStore, out: str, reuse_workers: bool
) -> None:
    """Run ``todo`` as Tune trials; ``reuse_workers``: a trial's worker process runs the next
    trial too (a local Ray: torch, gymnasium and the pipeline imported once per CPU, not once per
    trial; each run seeds itself and rebuilds its state, so results do not depend on what ran
    before). Not on a cluster: there a warm worker takes every short trial before the workers of
    nodes still starting up are ready (measured: all of smoke.yaml's 6 trials on the head of a
    two-node cluster), and trials long enough to need a cluster make a worker's start-up
    negligible."""
    from ray import tune

    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%d-%H%M%S")
    tune_state = store.root / "_tune"
    # Tune's state beside the results: on object storage through the same filesystem (so that
    # every node reaches it), locally the folder as before.
    storage: dict[str, Any] = (
        {"storage_path": tune_state.key, "storage_filesystem": tune_state.filesystem}
        if tune_state.remote
        else {"storage_path": str(tune_state)}
    )
    # mlflow's default file store under out/mlruns exists only for a local out (checked above).
    local_out = Path.cwd() if store.root.remote else store.root.path
    trainable = tune.with_resources(
        _trial, {"cpu": sweep.cpus_per_trial, "gpu": sweep.gpus_per_trial}
    )
    tuner = tune.Tuner(
        trainable,
        param_space={
            "config": tune.grid_search([config.model_dump_json() for config in todo]),
            "out": out,
            "imports": sweep.imports,
        },
        tune_config=tune.TuneConfig(
            reuse_actors=reuse_workers,
            trial_dirname_creator=lambda trial: f"trial-{trial.trial_id}",
            trial_name_creator=_trial_name,
        ),
        run_config=tune.RunConfig(
            name=f"{sweep.name}-{stamp}",
            **storage,
            failure_config=tune.FailureConfig(max_failures=sweep.max_failures),
            verbose=0,
            callbacks=[
                _progress_callback(len(todo)),
                *tune_callbacks(sweep.tracking, local_out, sweep.name, sweep.mlflow_tracking_uri),
            ],
        ),
    )
    grid = tuner.fit()
    for index in range(len(grid)):
        result = grid[index]
        if result.error is None:
            continue
        assert result.config is not None
        config = ExperimentConfig.model_validate_json(result.config["config"])
        if not store.is_finished(config.task, config.method, config.run_id()):
            from mbtrpo.pipeline import record_failure  # torch: the driver imports it only here

            message = str(result.error).strip().splitlines()[-1][:500]
            record_failure(config, store, f"trial failed for good: {message}")


def print_summary(store_root: str, outcome: SweepOutcome) -> None:
    """The closing table: every variant's headline numbers, then the counts."""
    from mbtrpo.summary import format_summary, summary_table

    print(format_summary(summary_table(ResultStore(store_root))))
    print(
        f"{outcome.ok} ok, {outcome.failed} failed, {outcome.skipped} were already finished "
        f"(of {outcome.total}); results in {store_root}",
        file=sys.stdout,
        flush=True,
    )
