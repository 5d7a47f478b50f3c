"""A quick text summary of a results directory: one line per (experiment, task, variant).

A variant is :class:`mbtrpo.report.variants.Variant`'s: runs that differ in a compared switch (say
``teacher.aggregation``) are never merged into one line.

This is the at-a-glance view printed by ``mbtrpo summary DIR`` and ``make demo``; the paper's
table and figures with bootstrap intervals are the analysis scripts' job.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.sections import ConfigError
from mbtrpo.report.variants import Variant, distinguishing, setting_id
from mbtrpo.results.records import Stage
from mbtrpo.results.store import ResultsError, ResultStore
from mbtrpo.tasks import task_measures


def _labels(runs: pd.DataFrame) -> list[str]:
    """Each run's line: its variant's label, and where two settings of one experiment and
    task share that label, the settings that tell them apart (never one merged line)."""
    configs = []
    for run_id, text in zip(runs["run_id"], runs["config"], strict=True):
        try:
            configs.append(ExperimentConfig.from_stored(str(text)))
        except ConfigError as error:
            raise ResultsError(f"run {run_id}: {error}") from None
    labels = [Variant.of(config).label for config in configs]
    settings = [setting_id(config) for config in configs]
    groups: dict[tuple[str, str, str], dict[str, ExperimentConfig]] = {}
    for config, label, setting in zip(configs, labels, settings, strict=True):
        groups.setdefault((config.experiment, config.task, label), {})[setting] = config
    suffix: dict[str, str] = {}
    for by_setting in groups.values():
        if len(by_setting) > 1:
            texts = distinguishing(list(by_setting.values()))
            suffix |= dict(zip(by_setting, texts, strict=True))
    return [
        f"{label} [{suffix[setting]}]" if setting in suffix else label
        for label, setting in zip(labels, settings, strict=True)
    ]


def mean_std_text(values: np.ndarray) -> str:
    """``12.3 ± 4.5`` over ``values`` (sample std), the value alone for one, ``–`` for none."""
    if len(values) == 0:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.1f}"
    return f"{values.mean():.1f} ± {values.std(ddof=1):.1f}"


def summary_table(
    store: ResultStore, tables: Mapping[str, pd.DataFrame] | None = None
) -> pd.DataFrame:
    """Per (experiment, task, variant): seeds, goals, steps to goal, collisions, the learner's
    final return, wall time.

    ``goals per run`` and ``collisions per epoch`` are mean ± std over runs (seeds);
    ``steps to goal`` is mean ± std over all goal-reaching episodes of those runs, as in the
    paper's Table I. ``final learner return`` is mean ± std over runs of each run's last
    deterministic evaluation (its ``eval_episodes`` episodes' mean return) and ``learner
    steps`` the most TRPO steps behind one; "–" and 0 for methods without a learner. Goals,
    steps to goal and collisions are "–" where nothing counted them: a task without a goal or
    collision predicate (HalfCheetah), or a method without a teacher (TRPO). Only runs with
    status ``ok`` count. ``tables``: the store's tables if already read (e.g. by
    :func:`mbtrpo.results.check.read_verified`), else read here.
    """

    def read(name: str) -> pd.DataFrame:
        return tables[name] if tables is not None else store.read(name)

    runs = read("runs")
    runs = runs[runs["status"] == "ok"].copy()
    if runs.empty:
        return pd.DataFrame()
    runs["variant"] = _labels(runs)
    all_curves = read("curves")
    curves = all_curves[all_curves["stage"] == Stage.TEACHER]
    evaluations = all_curves[
        (all_curves["stage"] == Stage.LEARNER) & all_curves["eval_return_mean"].notna()
    ]
    episodes = read("episodes")
    rows = []
    for (experiment, task, variant), group in runs.groupby(
        ["experiment", "task", "variant"], observed=True, sort=True
    ):
        ids = set(group["run_id"])
        config = ExperimentConfig.from_stored(str(group["config"].iloc[0]))
        counts_goals, counts_collisions = task_measures(config.task, config.task_options)
        run_curves = curves[curves["run_id"].isin(ids)]
        # Only a teacher's episodes count goals (the clone's and the evaluations' say whether
        # they reached it too, but they are not the planner's).
        run_episodes = episodes[
            episodes["run_id"].isin(ids) & (episodes["stage"].astype(str) == Stage.TEACHER)
        ]
        goals_per_run = (
            run_episodes.groupby("run_id", observed=True)["reached_goal"]
            .sum()
            .reindex(list(ids), fill_value=0)
            .to_numpy(float)
        )
        to_goal = run_episodes.loc[run_episodes["reached_goal"].astype(bool), "length"]
        counts_goals = counts_goals and bool(run_episodes["reached_goal"].notna().any())
        collisions = run_curves.groupby("run_id", observed=True)["collisions"].mean()
        # Each run's last evaluation (its learner's final policy, mean action).
        last = (
            evaluations[evaluations["run_id"].isin(ids)]
            .sort_values("step")
            .groupby("run_id", observed=True)
            .tail(1)
        )
        rows.append(
            {
                "experiment": experiment,
                "task": task,
                "variant": variant,
                "seeds": len(ids),
                "epochs": int(run_curves["step"].max()) if len(run_curves) else 0,
                "goals per run": mean_std_text(goals_per_run) if counts_goals else "–",
                "goals (all runs)": int(goals_per_run.sum()) if counts_goals else "–",
                "steps to goal": mean_std_text(to_goal.to_numpy(float)),
                "collisions per epoch": (
                    mean_std_text(collisions.to_numpy(float)) if counts_collisions else "–"
                ),
                "reward per epoch": mean_std_text(
                    run_curves.groupby("run_id", observed=True)["reward"].mean().to_numpy(float)
                ),
                "final learner return": mean_std_text(last["eval_return_mean"].to_numpy(float)),
                "learner steps": int(last["learner_samples"].max()) if len(last) else 0,
                "wall time per run (s)": mean_std_text(group["wall_time_s"].to_numpy(float)),
            }
        )
    return pd.DataFrame(rows)


def format_summary(table: pd.DataFrame) -> str:
    """The summary as a Markdown table (or a note when there is nothing to show)."""
    if table.empty:
        return "no finished runs"
    from mbtrpo.report.document import markdown_table  # escapes names (e.g. an experiment's)

    return markdown_table(table)
