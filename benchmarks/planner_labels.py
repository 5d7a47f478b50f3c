"""What the planners' denoised labels add to a plan (``top-k`` and ``weighted``, recorded in every
state the teacher plans, so that transfer variants with any label share one teacher).

In one process, alternating, on the default 2x500 dynamics model (untrained: planning cost does
not depend on the weights) and H=10, the CPU time of one plan with and without the labels:
random shooting at K=400 and the effective-action planner (pool reading) on Pothole states.
The last line is a JSON object with the CPU, each planner's ms per plan both ways and
``ratio_labels_over_none`` (target: within a few per cent of 1).

    python benchmarks/planner_labels.py [--task pothole|halfcheetah] [--repeats 300]
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from untrained_planners import UntrainedSetup

from mbtrpo.provenance import cpu_description
from mbtrpo.types import LabelSettings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="pothole")
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    setup = UntrainedSetup(args.task)
    labels = LabelSettings(top_k=10, temperature=1.0)
    arms = {"labels": setup.planners(labels), "none": setup.planners(None)}
    spent = {(arm, name): 0.0 for arm in arms for name in arms[arm]}
    for _ in range(args.repeats):
        for arm, built in arms.items():  # alternating: both arms see the same machine load
            for name, planner in built.items():
                started = time.thread_time()
                planner.plan(setup.observation)
                spent[arm, name] += time.thread_time() - started
    result: dict[str, object] = {"task": args.task, "cpu": cpu_description()}
    for name in arms["none"]:
        with_ms = 1000 * spent["labels", name] / args.repeats
        without_ms = 1000 * spent["none", name] / args.repeats
        result[f"{name}_ms_with_labels"] = round(with_ms, 3)
        result[f"{name}_ms_without"] = round(without_ms, 3)
        result[f"{name}_ratio_labels_over_none"] = round(with_ms / without_ms, 3)
        print(f"{name}: {with_ms:.3f} ms with labels, {without_ms:.3f} ms without")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
