"""Searching constants with Ray Tune + Optuna (TPE): ``mbtrpo tune FILE``.

A tune file (its format and checks: :mod:`mbtrpo.sweep.tune_file`) names an experiment (task,
method, seed, base configuration), a search space over dotted configuration keys, an objective
and a budget.

Objectives: ``teacher_goals`` (goals reached so far), ``teacher_reward`` (mean summed reward per
epoch so far), reported after every teacher epoch; ``eval_return`` (latest evaluation return)
and ``eval_return_mean`` (mean of the evaluations so far: rewards learning fast), reported after
every learner evaluation. The scheduler (ASHA or median stopping) stops poor trials on those
reports. The Optuna study lives in ``OUT/optuna.journal`` (``optuna.storages.JournalStorage``:
open it with ``optuna-dashboard OUT/optuna.journal``); a search started again with ``--resume``
continues it. At the end ``OUT/best_config.yaml`` (ready for ``mbtrpo run --config``) and
``OUT/trials.parquet`` (every trial: parameters, objective, state) are written. Finished trials
also write their runs to the result store in ``OUT``. ``OUT`` may be an object-storage URI
(``s3://bucket/prefix``): the results and Tune's state go there, the journal's working copy
stays on the driver's disk and is mirrored into ``OUT`` (:mod:`mbtrpo.sweep.tune_journal`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
import pyarrow as pa
import yaml

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.sections import ConfigError
from mbtrpo.errors import error_line
from mbtrpo.progress import Progress
from mbtrpo.results.check import verify_store
from mbtrpo.results.storage import Location
from mbtrpo.results.store import ResultsError, ResultStore, write_table
from mbtrpo.sweep.errors import SweepError
from mbtrpo.sweep.files import (
    resolve_imports,
)
from mbtrpo.sweep.ray_address import check_address
from mbtrpo.sweep.ray_tune import check_resources, check_storage, connect
from mbtrpo.sweep.tracking import mlflow_store_problem, tune_callbacks
from mbtrpo.sweep.trial import run_trial
from mbtrpo.sweep.tune_file import TEACHER_METRICS, TuneSpec, load_tune_file, tune_config
from mbtrpo.sweep.tune_journal import MirrorJournal, fetch_journal, journal_backend, mirror_journal

if TYPE_CHECKING:
    from mbtrpo.core.learner import Evaluation
    from mbtrpo.core.teacher_state import EpochMetrics


def _tune_trial(params: dict[str, Any], spec_json: str, out: str, imports: list[str]) -> None:
    """One search trial: the base experiment with the sampled constants, reporting the objective."""
    from ray import tune

    spec = TuneSpec.model_validate_json(spec_json)
    metric = spec.objective.metric

    def config_of() -> ExperimentConfig:
        try:
            return tune_config(spec, params)
        except ConfigError as error:
            raise ValueError(f"sampled constants rejected: {error}") from None

    state: dict[str, float] = {
        "goals": 0.0,
        "reward": 0.0,
        "epochs": 0.0,
        "evals": 0.0,
        "eval_sum": 0.0,
    }
    last: dict[str, float] = {}

    def report(objective: float, **final: float | bool) -> None:
        last["objective"] = objective
        tune.report({"objective": objective, **final})

    def on_epoch(metrics: EpochMetrics) -> None:
        state["goals"] += metrics.goals
        state["reward"] += metrics.reward
        state["epochs"] += 1
        if metric == "teacher_goals":
            report(state["goals"])
        elif metric == "teacher_reward":
            report(state["reward"] / state["epochs"])

    def on_evaluation(evaluation: Evaluation) -> None:
        state["evals"] += 1
        state["eval_sum"] += evaluation.return_mean
        if metric == "eval_return":
            report(evaluation.return_mean)
        elif metric == "eval_return_mean":
            report(state["eval_sum"] / state["evals"])

    summary = run_trial(imports, config_of, out, Progress(on_epoch, on_evaluation))
    if summary.status != "ok":
        raise RuntimeError(f"run failed: {summary.error}")
    # A last report once the run's rows are written (the scheduler's max_t counts it), with
    # the run's headline numbers, so that Tune's ResultGrid finds them in each trial's last
    # result; FINISHED marks a trial that ran to its end (not one a scheduler stopped).
    report(
        last.get("objective", math.nan),
        **{FINISHED: True},
        goals=summary.goals,
        real_samples=summary.real_samples,
        eval_return_last=summary.eval_last if summary.eval_last is not None else math.nan,
    )


FINISHED = "run_finished"
"""The key of a trial's last report, true once its run's rows are written."""


def pruning_search(base: type[Any]) -> type[Any]:
    """Ray's ``OptunaSearch`` telling Optuna that a trial a scheduler stopped (ASHA, the median
    rule) was **pruned**: Ray's own tells Optuna it completed with its partial objective, which
    Optuna's samplers then learn from as if final. ``base`` is the class (imported late: Ray)."""
    import optuna

    class PruningOptunaSearch(base):  # type: ignore[misc]
        def on_trial_complete(
            self, trial_id: str, result: dict[str, Any] | None = None, error: bool = False
        ) -> None:
            stopped = result is not None and not error and not result.get(FINISHED, False)
            if not stopped or trial_id in self._completed_trials:
                super().on_trial_complete(trial_id, result, error)
                return
            self._ot_study.tell(self._ot_trials[trial_id], state=optuna.trial.TrialState.PRUNED)
            self._completed_trials.add(trial_id)

    return PruningOptunaSearch


def run_tune(
    path: str | Path,
    out: str | None,
    address: str | None,
    resume: bool,
    shared_storage: bool = False,
) -> Location:
    """Run (or, with ``resume``, continue) the search of a tune file; returns where its
    results are (a local folder or an object-storage prefix)."""
    import optuna
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler, MedianStoppingRule
    from ray.tune.search import ConcurrencyLimiter
    from ray.tune.search.optuna import OptunaSearch

    spec, space = load_tune_file(path)
    check_address(address)  # before the store and the journal are made
    try:
        location = Location.of(out or f"results/{spec.name}")
        store = ResultStore.open(location if location.remote else location.path.resolve())
        verify_store(store.root)
    except ResultsError as error:
        raise SweepError(str(error)) from None
    root = store.root
    problem = mlflow_store_problem(
        list(spec.tracking), spec.mlflow_tracking_uri, str(root), root.remote
    )
    if problem is not None:
        raise SweepError(problem)
    experiment_dir = root / "_tune" / spec.name
    try:
        started = experiment_dir.is_dir()
        if started and not resume:
            raise SweepError(f"{root} already holds the search {spec.name}; pass --resume to go on")
        fetch_journal(root)
    except (OSError, pa.ArrowException, ResultsError) as error:
        raise SweepError(f"--out {root}: {error_line(error)}") from None
    where = connect(address, spec.cpus_per_trial, spec.gpus_per_trial)
    check_storage(str(root), local=where == "local" or shared_storage)
    check_resources(spec.cpus_per_trial, spec.gpus_per_trial, local=where == "local")
    store.initialise()
    storage = optuna.storages.JournalStorage(journal_backend(root))
    searcher = ConcurrencyLimiter(
        pruning_search(OptunaSearch)(
            space,
            metric="objective",
            mode=spec.objective.mode,
            study_name=spec.name,
            storage=storage,
            seed=spec.seed,
        ),
        max_concurrent=spec.budget.max_concurrent,
    )
    try:
        mirror_journal(root)  # the study as opened, before Tune saves any state that names it
    except (OSError, pa.ArrowException) as error:
        raise SweepError(f"--out {root}: {error_line(error)}") from None
    base = tune_config(spec, {})
    reports = (
        base.teacher.epochs
        if spec.objective.metric in TEACHER_METRICS
        else base.learner.max_evaluations()
    )
    scheduler: Any = None
    if spec.scheduler.type == "asha":
        scheduler = ASHAScheduler(
            time_attr="training_iteration",
            max_t=reports + 1,
            grace_period=spec.scheduler.grace_period,
            reduction_factor=spec.scheduler.reduction_factor,
        )
    elif spec.scheduler.type == "median":
        scheduler = MedianStoppingRule(
            time_attr="training_iteration", grace_period=spec.scheduler.grace_period
        )
    trainable = tune.with_resources(
        tune.with_parameters(
            _tune_trial,
            spec_json=spec.model_dump_json(),
            out=str(root),
            imports=resolve_imports(spec.imports, Path(path).parent),
        ),
        {"cpu": spec.cpus_per_trial, "gpu": spec.gpus_per_trial},
    )
    # Tune's state beside the results: on object storage through the same filesystem (every
    # node reaches it), locally the folder.
    filesystem = root.filesystem if root.remote else None
    tune_state = (root / "_tune").key if root.remote else str(root / "_tune")
    if resume and started:
        tuner = tune.Tuner.restore(
            experiment_dir.key if root.remote else str(experiment_dir),
            trainable,
            resume_errored=True,
            storage_filesystem=filesystem,
        )
    else:
        # mlflow's default file store under OUT/mlruns exists only for a local out (above).
        local_out = None if root.remote else root.path  # never the current directory
        tuner = tune.Tuner(
            trainable,
            tune_config=tune.TuneConfig(
                metric="objective",
                mode=spec.objective.mode,
                search_alg=searcher,
                scheduler=scheduler,
                num_samples=spec.budget.trials,
            ),
            run_config=tune.RunConfig(
                name=spec.name,
                storage_path=tune_state,
                storage_filesystem=filesystem,
                verbose=1,
                callbacks=[
                    *tune_callbacks(
                        list(spec.tracking), local_out, spec.name, spec.mlflow_tracking_uri
                    ),
                    *([MirrorJournal(root)] if root.remote else []),
                ],
            ),
        )
    try:
        grid = tuner.fit()
    finally:
        mirror_journal(root)
    _write_outcome(root, spec, grid)
    return root


def _state(result: Any) -> str:
    """ERROR (it raised), PRUNED (a scheduler stopped it) or TERMINATED (it ran to its end)."""
    if result.error:
        return "ERROR"
    return "TERMINATED" if (result.metrics or {}).get(FINISHED, False) else "PRUNED"


def _write_outcome(root: Location, spec: TuneSpec, grid: Any) -> None:
    frame = grid.get_dataframe()
    keep = [
        c
        for c in frame.columns
        if c.startswith("config/")
        or c in ("trial_id", "objective", "training_iteration", "time_total_s", "done")
    ]
    trials = frame[keep].rename(columns=lambda c: c.removeprefix("config/"))
    if "objective" not in trials:  # no trial reported (each failed before its first epoch)
        trials["objective"] = math.nan
    trials["state"] = [_state(grid[i]) for i in range(len(grid))]
    trials = trials.astype({c: "string" for c in trials.columns if trials[c].dtype == object})
    write_table(pa.Table.from_pandas(trials, preserve_index=False), root / "trials.parquet")
    finite = trials[pd.to_numeric(trials["objective"], errors="coerce").notna()]
    if (finite["state"] == "TERMINATED").any():  # a stopped trial's objective is partial
        finite = finite[finite["state"] == "TERMINATED"]
    if finite.empty:
        return
    best_row = finite.sort_values("objective", ascending=spec.objective.mode == "min").iloc[0]
    best = {key: best_row[key] for key in spec.search_space}
    best = {k: (v.item() if hasattr(v, "item") else v) for k, v in best.items()}
    config = tune_config(spec, best)
    text = (
        f"# Best of search {spec.name}: objective {spec.objective.metric} = "
        f"{best_row['objective']} ({spec.objective.mode})\n"
        + yaml.safe_dump(json.loads(config.canonical_json()), sort_keys=True)
    )
    (root / "best_config.yaml").write_bytes(text.encode())  # whole: renamed into place, or one PUT
