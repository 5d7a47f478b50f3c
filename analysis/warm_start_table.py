"""The table of ``analysis/what_turns_the_learner.py``'s rows beside the stored runs.

    python analysis/warm_start_table.py ROWS.jsonl STORE

Per transfer run of ROWS: its variant and seed, then for the stored run (the clone's weights
and statistics, as the run warm-started TRPO) and for each mode in ROWS (``weights``: the
clone's weights, a fresh normaliser; ``statistics``: TRPO's own weights, the clone's
normaliser) the final deterministic evaluation return and the gait of the last evaluation
(the task's rule on each episode; a run's gait is the one more than half of them show).
A ``statistics`` row of behaviour cloning depends only on the teacher's states and the seed, so
the variants on one teacher share it: it is shown once per teacher and seed, on the paper's BC
row (a DAgger clone's statistics hold its rollouts' states too: its own row shows them).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import pandas as pd

from mbtrpo.report.gaits import majority_gait
from mbtrpo.results.store import ResultStore
from mbtrpo.tasks import make_task


def stored_gait(episodes: pd.DataFrame, run_id: str) -> str:
    """The gait of ``run_id``'s last evaluation's deterministic episodes (HalfCheetah's rule)."""
    rule = make_task("halfcheetah").gait
    assert rule is not None
    own = episodes[(episodes["run_id"] == run_id) & (episodes["stage"] == "evaluation")]
    last = own[
        (own["evaluation"] == own["evaluation"].max()) & (own["protocol"] == "deterministic")
    ]
    gaits = Counter(str(rule(json.loads(text))) for text in last["behaviour"])
    return majority_gait(gaits)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rows", type=Path)
    parser.add_argument("store")
    args = parser.parse_args()
    rows = [json.loads(line) for line in args.rows.read_text().splitlines() if line.strip()]
    store = ResultStore.open(args.store, create=False)
    runs = store.read("runs").set_index("run_id")
    curves = store.read("curves")
    episodes = store.read("episodes")
    learner = curves[curves["stage"] == "learner"].sort_values("learner_samples")
    final = learner.groupby("run_id")["eval_return_mean"].last()
    by_run: dict[str, dict[str, dict]] = {}
    for row in rows:
        by_run.setdefault(row["run_id"], {})[row["mode"]] = row
    print("| variant | seed | as the run did | fresh statistics | teacher's statistics alone |")
    print("|---|---|---|---|---|")
    for run_id, modes in by_run.items():
        config = json.loads(runs.loc[run_id, "config"])
        transfer = config.get("transfer", {})
        labels = transfer.get("labels", "executed")
        dagger = transfer.get("dagger_iterations", 0) > 0
        name = "top-k labels" if labels == "top-k" else "the paper's BC"
        variant = f"{config['method']}, {name}{' + DAgger' if dagger else ''}"
        cells = [f"{final[run_id]:.1f}, {stored_gait(episodes, run_id)}"]
        for mode in ("weights", "statistics"):
            row = modes.get(mode)
            # The teacher's statistics alone: one per teacher and seed, shown on the BC row (a
            # DAgger clone's statistics hold its rollouts' states too: shown on its own row).
            shown = row is not None and (mode == "weights" or labels == "executed" or dagger)
            cells.append(f"{row['final_return']:.1f}, {row['gait']}" if shown else "–")
        print(f"| {variant} | {config['seed']} | {' | '.join(cells)} |")


if __name__ == "__main__":
    main()
