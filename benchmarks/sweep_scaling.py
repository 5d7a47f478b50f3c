"""Parallel speed-up of `mbtrpo sweep` on two CPUs over the same runs one after another.

Runs N independent Pothole planner experiments (different seeds) twice, in one invocation:
through `mbtrpo sweep` on a local Ray with 2 CPUs (Ray start-up included, as a user pays it),
and one after another in this process with `run_experiment`. Prints both times and, on the last
line, a JSON object with ``ratio_parallel_over_sequential`` (target <= 0.55 on 2 cores).

    python benchmarks/sweep_scaling.py [--runs 4] [--epochs 4]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from mbtrpo.config import build_config
from mbtrpo.pipeline import run_experiment
from mbtrpo.results import ResultStore

REPO = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--epochs", type=int, default=4)
    args = parser.parse_args()
    seeds = list(range(args.runs))
    base = {"teacher": {"epochs": args.epochs}}
    with tempfile.TemporaryDirectory() as scratch:
        sweep_file = Path(scratch) / "scaling.yaml"
        sweep_file.write_text(
            yaml.safe_dump(
                {
                    "name": "scaling",
                    "base": base,
                    "grids": [{"tasks": ["pothole"], "methods": ["eff-planner"], "seeds": seeds}],
                }
            )
        )
        started = time.perf_counter()
        swept = subprocess.run(
            [
                sys.executable,
                "-m",
                "mbtrpo",
                "sweep",
                str(sweep_file),
                "--out",
                str(Path(scratch) / "parallel"),
            ],
            capture_output=True,
            text=True,
            cwd=REPO,
        )
        parallel = time.perf_counter() - started
        if swept.returncode != 0:
            raise SystemExit(f"sweep failed: {swept.stderr[-2000:]}")
        print(f"parallel (mbtrpo sweep, 2 CPUs): {parallel:.1f} s")

        store = ResultStore.open(Path(scratch) / "sequential")
        started = time.perf_counter()
        for seed in seeds:
            config = build_config(
                base, {"experiment": "scaling", "method": "eff-planner", "seed": seed}
            )
            run_experiment(config, store)
        sequential = time.perf_counter() - started
        print(f"sequential (one process): {sequential:.1f} s")
    print(
        json.dumps(
            {
                "runs": args.runs,
                "epochs": args.epochs,
                "parallel_s": parallel,
                "sequential_s": sequential,
                "ratio_parallel_over_sequential": parallel / sequential,
            }
        )
    )


if __name__ == "__main__":
    main()
