"""What Figure 9 at the paper's transfer budget costs, per teacher and per transfer variant, from
the CPU seconds its runs recorded (``cpu_time_s``: all of a run's threads, so a loaded machine
stretches it less than the wall time).

    python analysis/fig9_transfer_cost.py [STORE] [--seeds 10] [--cores 2]

In each seed's sweep file the paper's BC run is the first run of its planner's teacher, so it
makes the teacher (``mbtrpo.run.teachers``) and every other variant takes it from the store:
a BC run's seconds are its teacher's and its own learner's. A teacher alone is estimated as the
BC run less the top-k run of the same seed and planner, whose transfer and TRPO stages are as
dear (the same 100,000 pairs and 300k steps; top-k labels are the planner's own candidates,
recorded while it plans). Per variant: the runs, the mean and range of their CPU seconds.
Then the total for ``--seeds`` seeds of every variant found, in CPU-hours and in hours on
``--cores`` cores (one run per core, a sweep's default) or on nodes of that size. Prints Markdown.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from mbtrpo.report.load import load
from mbtrpo.results.store import ResultsError

BC = ("executed", 0)
"""A run's (labels, DAgger iterations) for the paper's BC, the run that makes the teacher."""
TOP_K = ("top-k", 0)


def _variant(config: dict) -> tuple[str, str, int, str]:
    """(method, labels, DAgger iterations, observation statistics) of a stored config."""
    if config["method"] == "trpo":  # no transfer: a variant of its own, never BC's
        return ("trpo", "", 0, "")
    transfer = config["transfer"]
    return (
        config["method"],
        transfer.get("labels", "executed"),
        int(transfer.get("dagger_iterations", 0)),
        transfer.get("observation_statistics", "teacher"),
    )


def _makes_teacher(variant: tuple[str, str, int, str]) -> bool:
    """Whether runs of ``variant`` make their seed's teacher: the paper's BC, first in each
    seed's file, with the teacher's statistics (a fresh-statistics file runs after its seed's)."""
    return variant[1:3] == BC and variant[3] == "teacher"


def _words(variant: tuple[str, str, int, str]) -> str:
    method, labels, dagger, statistics = variant
    if method == "trpo":
        return "TRPO from scratch"
    parts = [{"mbtrpo": "MB-TRPO", "mbmf": "MB-MF"}.get(method, method)]
    parts.append("top-k labels" if labels == "top-k" else "BC on executed actions")
    if dagger:
        parts.append(f"DAgger ×{dagger}")
    if statistics != "teacher":
        parts.append(f"{statistics} statistics")
    return ", ".join(parts)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store", nargs="?", default="data/cheetah-fig9-transfer")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--cores", type=int, default=2)
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.cores < 1:
        print("fig9_transfer_cost: --seeds and --cores must be at least 1", file=sys.stderr)
        return 2
    if not Path(args.store).is_dir():
        print(f"fig9_transfer_cost: no store at {args.store}", file=sys.stderr)
        return 2
    try:
        runs = load(Path(args.store)).runs
    except ResultsError as error:  # empty, damaged or not a store: named, not a traceback
        print(f"fig9_transfer_cost: {error}", file=sys.stderr)
        return 2
    seconds: dict[tuple[str, str, int, str], dict[int, float]] = defaultdict(dict)
    for _, run in runs.iterrows():
        config = json.loads(run["config"])
        if config["method"] not in ("mbtrpo", "mbmf", "trpo") or not run["cpu_time_s"] > 0:
            continue
        seconds[_variant(config)][int(run["seed"])] = float(run["cpu_time_s"])

    teachers: dict[str, list[float]] = defaultdict(list)
    for variant, by_seed in seconds.items():
        if not _makes_teacher(variant):
            continue
        method = variant[0]
        top_k = seconds.get((method, *TOP_K, "teacher"), {})
        teachers[method] += [s - top_k[seed] for seed, s in by_seed.items() if seed in top_k]

    print("| variant | runs | CPU-s per run, mean (range) |")
    print("|---|---|---|")
    total_per_seed = 0.0
    for variant in sorted(seconds):
        values = list(seconds[variant].values())
        made = " (makes the teacher)" if _makes_teacher(variant) else ""
        print(
            f"| {_words(variant)}{made} | {len(values)} | {np.mean(values):,.0f} "
            f"({min(values):,.0f}–{max(values):,.0f}) |"
        )
        total_per_seed += float(np.mean(values))
    for method, values in sorted(teachers.items()):
        print(
            f"| the {method} teacher alone (BC run − top-k run) | {len(values)} | "
            f"{np.mean(values):,.0f} ({min(values):,.0f}–{max(values):,.0f}) |"
        )
    # One seed on its own node: its variants wait for its teachers, so the node takes at
    # least the dearest teacher-making run and the dearest run after it, however many cores.
    means = {
        variant: float(np.mean(list(by_seed.values()))) for variant, by_seed in seconds.items()
    }
    makers = [s for v, s in means.items() if _makes_teacher(v)]
    takers = [s for v, s in means.items() if v[0] != "trpo" and not _makes_teacher(v)]
    path = (max(makers, default=0.0) + max(takers, default=0.0)) / 3600
    per_node = max(total_per_seed / 3600 / args.cores, path)
    hours = total_per_seed * args.seeds / 3600
    print(
        f"\nEvery variant found, {args.seeds} seeds: {hours:,.1f} CPU-hours "
        f"({total_per_seed / 3600:,.2f} per seed); about {hours / args.cores:,.1f} h on one "
        f"{args.cores}-core machine; on {args.seeds} such nodes of a Ray cluster, one seed per "
        f"node, about {per_node:,.1f} h (a seed's variants wait for its teachers: its dearest "
        f"teacher-making run and the dearest run after it take {path:,.1f} h)."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
