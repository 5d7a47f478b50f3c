"""Reading a results directory for the report, and choosing the runs behind each artefact.

Only runs with status ``ok`` count; curves and episodes of other runs (failed, or still being
written: a run's ``runs`` row comes last) are dropped. A *setting* is a run's configuration
without its seed, experiment name, thread count and the sections its method never reads: runs
of one setting differ only by seed, and only such runs are averaged together.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
from pydantic import ValidationError

from mbtrpo.config import ExperimentConfig
from mbtrpo.results import TABLES, ResultsError, ResultStore

IGNORED_KEYS = ("seed", "experiment", "threads")
"""Configuration keys that do not make runs different settings."""

LABELS = {
    "eff-planner": "effective-action planner (ours)",
    "rs-planner": "random-shooting planner (Nagabandi et al.)",
    "trpo": "TRPO",
    "mbtrpo": "MB-TRPO (ours)",
    "mbmf": "MB-MF (Nagabandi et al.)",
}
"""How the report names each method (the paper's names)."""
VARIANT = "-critic"
"""Suffix of the keys of learner variants run with critic pre-training (off by default)."""


@dataclass(frozen=True)
class ReportData:
    """The tables of a results directory, reduced to finished runs."""

    root: Path
    runs: pd.DataFrame
    """``ok`` runs with extra columns: aggregation, critic_pretraining, setting, epochs,
    steps_per_epoch, pretrain_samples."""
    failed: pd.DataFrame
    """Runs whose status is not ``ok``."""
    curves: pd.DataFrame
    episodes: pd.DataFrame


def _config(text: Any) -> dict[str, Any]:
    try:
        value = json.loads(str(text))
    except ValueError:
        return {}
    return value if isinstance(value, dict) else {}


def setting_of(config: dict[str, Any]) -> dict[str, Any]:
    """The configuration that makes runs comparable: no seed, experiment, threads, unused parts."""
    unused: set[str] = set()  # a configuration this version cannot validate: compare it whole
    with contextlib.suppress(ValidationError):
        unused = ExperimentConfig.model_validate(config).unused_sections()
    return {k: v for k, v in config.items() if k not in IGNORED_KEYS and k not in unused}


def setting_id(config: dict[str, Any]) -> str:
    """A short id of :func:`setting_of` (8 hex digits), shown in the report."""
    canonical = json.dumps(setting_of(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:8]


def _derived(runs: pd.DataFrame) -> pd.DataFrame:
    configs = [_config(text) for text in runs["config"]]
    teacher = [config.get("teacher", {}) for config in configs]
    learner = [config.get("learner", {}) for config in configs]
    return runs.assign(
        aggregation=[bool(t.get("aggregation", True)) for t in teacher],
        critic_pretraining=[bool(x.get("critic_pretraining", False)) for x in learner],
        setting=[setting_id(config) for config in configs],
        epochs=[t.get("epochs") for t in teacher],
        steps_per_epoch=[t.get("steps_per_epoch", 512) for t in teacher],
        pretrain_samples=[t.get("pretrain_samples") for t in teacher],
    )


def load(results_dir: str | Path) -> ReportData:
    """Read ``results_dir``; :class:`ResultsError` (one line) if it is unusable or holds no runs."""
    store = ResultStore.open(results_dir, create=False)
    tables: dict[str, pd.DataFrame] = {}
    for name in TABLES:
        try:
            tables[name] = store.read(name)
        except (pa.ArrowException, OSError) as error:
            first_line = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise ResultsError(f"{results_dir}: table {name} is unreadable: {first_line}") from None
    runs = tables["runs"]
    if runs.empty:
        raise ResultsError(f"{results_dir} holds no runs")
    ok = runs["status"] == "ok"
    finished = _derived(runs[ok].reset_index(drop=True))
    ids = set(finished["run_id"])
    curves, episodes = tables["curves"], tables["episodes"]
    return ReportData(
        root=Path(results_dir),
        runs=finished,
        failed=runs[~ok].reset_index(drop=True),
        curves=curves[curves["run_id"].isin(ids)].reset_index(drop=True),
        episodes=episodes[episodes["run_id"].isin(ids)].reset_index(drop=True),
    )


@dataclass(frozen=True)
class Selection:
    """The runs of one method and variant behind an artefact: one setting, one run per seed."""

    task: str
    method: str
    label: str
    runs: pd.DataFrame
    """Chosen runs, sorted by seed (empty when there are none)."""
    excluded: pd.DataFrame
    """Runs of the same method and variant left out (another setting, or a repeated seed)."""

    @property
    def run_ids(self) -> list[str]:
        return [str(run_id) for run_id in self.runs["run_id"]]

    @property
    def seeds(self) -> list[int]:
        return [int(seed) for seed in self.runs["seed"]]

    @property
    def empty(self) -> bool:
        return self.runs.empty


def select(
    data: ReportData,
    task: str,
    method: str,
    label: str,
    aggregation: bool = True,
    critic_pretraining: bool = False,
) -> Selection:
    """The runs of ``method`` on ``task`` with the given variant flags.

    The variant flags apply where the method has them (aggregation: methods with a teacher;
    critic pre-training: mbmf and mbtrpo). Of several settings the one with most seeds is taken
    (ties: the most recently finished); a seed run twice in it counts once (the latest).
    """
    runs = data.runs
    match = (runs["task"] == task) & (runs["method"] == method)
    if method != "trpo":
        match &= runs["aggregation"] == aggregation
    if method in ("mbmf", "mbtrpo"):
        match &= runs["critic_pretraining"] == critic_pretraining
    candidates = runs[match]
    if candidates.empty:
        return Selection(task, method, label, candidates, candidates)
    ranked = (
        candidates.groupby("setting")
        .agg(seeds=("seed", "nunique"), latest=("finished_at", "max"))
        .sort_values(["seeds", "latest"], ascending=False)
    )
    best = ranked.index[0]
    chosen = (
        candidates[candidates["setting"] == best]
        .sort_values("finished_at")
        .drop_duplicates("seed", keep="last")
        .sort_values("seed")
    )
    excluded = candidates[~candidates["run_id"].isin(set(chosen["run_id"]))]
    return Selection(task, method, label, chosen.reset_index(drop=True), excluded)


def learner_selections(data: ReportData, task: str) -> dict[str, Selection]:
    """MB-TRPO, MB-MF and TRPO on ``task`` as configured by default (no critic pre-training),
    and the variants with critic pre-training that have runs (keys ``mbtrpo-critic``, ...)."""
    chosen = {m: select(data, task, m, LABELS[m]) for m in ("mbtrpo", "mbmf", "trpo")}
    for method in ("mbtrpo", "mbmf"):
        label = f"{LABELS[method]}, critic pre-training"
        variant = select(data, task, method, label, critic_pretraining=True)
        if not variant.empty:
            chosen[method + VARIANT] = variant
    return chosen
