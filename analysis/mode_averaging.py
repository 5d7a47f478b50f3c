"""The mode-averaging experiment on Pothole: MB-TRPO's clone of all its teacher's transitions
against clones of one side of the largest pothole only, paired on the same teachers.

    python analysis/mode_averaging.py data/fig8-transfer [--out results/mode-averaging.csv]

Reads the store's MB-TRPO runs with the paper's BC (labels executed, no DAgger): the runs with
no ``transfer.behaviour_filter`` are the all-data arm, those with
``{large_pothole_side: +1}`` or ``{-1}`` the one-side arms (sweeps/fig8_mode_averaging.yaml).
For each run, the clone's deterministic episode from the teacher's start (Pothole's start is
fixed: every deterministic clone episode is the same) gives the steps inside potholes, whether
it reached the goal (the ``reached_goal`` column, or, in rows written before it, an episode
shorter than the time limit: the goal is Pothole's only termination by default) and the side it
passed the largest pothole. Prints a table per arm and paired tests of each one-side arm
against the all-data arm on the same seeds (scipy: the paired t-test and Wilcoxon's signed-rank
test, two-sided, α = 0.05, no adjustment: a description, not one of the report's verdicts).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pandas as pd
from scipy import stats

from mbtrpo.results.check import read_verified

ALL, LEFT, RIGHT = "all data", "left only (+1)", "right only (-1)"
TIME_LIMIT = 400


def _arm(config: str) -> str | None:
    """The arm of a run's stored configuration (None: another transfer variant)."""
    transfer = json.loads(config).get("transfer", {})
    if transfer.get("labels", "executed") != "executed" or transfer.get("dagger_iterations", 0):
        return None
    wanted = transfer.get("behaviour_filter")
    if wanted is None:
        return ALL
    side = float(wanted.get("large_pothole_side", math.nan))
    return {1.0: LEFT, -1.0: RIGHT}.get(side)


def per_run(store: Path) -> pd.DataFrame:
    """One row per MB-TRPO run of an arm: seed, arm, pothole steps, goal reached, side."""
    tables = read_verified(store)
    runs = tables["runs"]
    runs = runs[(runs["status"] == "ok") & (runs["method"].astype(str) == "mbtrpo")].copy()
    runs["arm"] = runs["config"].map(_arm)
    runs = runs[runs["arm"].notna()]
    episodes = tables["episodes"]
    clone = episodes[
        (episodes["stage"].astype(str) == "clone") & (episodes["protocol"] == "deterministic")
    ]
    first = clone.sort_values("episode").groupby("run_id").first().reset_index()
    merged = runs[["run_id", "seed", "arm"]].merge(first, on="run_id")
    behaviour = merged["behaviour"].map(json.loads)
    reached = merged["reached_goal"].where(
        merged["reached_goal"].notna(), merged["length"] < TIME_LIMIT
    )
    return pd.DataFrame(
        {
            "seed": merged["seed"],
            "arm": merged["arm"],
            "pothole_steps": behaviour.map(lambda b: b["pothole_steps"]),
            "reached_goal": reached.astype(bool),
            "large_pothole_side": behaviour.map(lambda b: b["large_pothole_side"]),
            "episode_return": merged["episode_return"],
            "length": merged["length"],
        }
    ).sort_values(["arm", "seed"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    table = per_run(args.store)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.out, index=False)
    print(table.to_string(index=False))
    print()
    summary = table.groupby("arm").agg(
        seeds=("seed", "count"),
        pothole_steps_mean=("pothole_steps", "mean"),
        pothole_steps_std=("pothole_steps", "std"),
        goal_reached=("reached_goal", "mean"),
        return_mean=("episode_return", "mean"),
    )
    print(summary.to_string())
    wide = table.pivot(index="seed", columns="arm", values="pothole_steps")
    base = ALL
    for arm in (LEFT, RIGHT):
        if arm not in wide or base not in wide:
            continue
        paired = wide[[base, arm]].dropna()
        if len(paired) < 2:
            continue
        difference = paired[arm] - paired[base]
        t = stats.ttest_rel(paired[arm], paired[base])
        w = stats.wilcoxon(paired[arm], paired[base]) if difference.any() else None
        wilcoxon = f"Wilcoxon p = {w.pvalue:.3g}" if w is not None else "Wilcoxon: all equal"
        print(
            f"{arm} - {base}, pothole steps: {difference.mean():+.1f} ± {difference.std():.1f} "
            f"over {len(paired)} paired seeds; paired t p = {t.pvalue:.3g}; {wilcoxon}"
        )


if __name__ == "__main__":
    main()
