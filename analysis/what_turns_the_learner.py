"""What turns a HalfCheetah learner onto its back: the clone's weights or its statistics?

    python analysis/what_turns_the_learner.py STORE RUN_ID [RUN_ID ...] [--modes ...] [--out FILE]

A transfer run warm-starts TRPO from its clone in two ways at once (:func:`warm_start`): the
clone's weights and log std become TRPO's actor, and TRPO's observation normaliser starts from
the statistics the clone was trained on, the teacher's states (``count`` of them: about 100,000,
so they weigh on the normaliser for most of the 300k learner steps). The HalfCheetah teachers
of ``data/cheetah-fig9-transfer`` run on their backs, so those statistics say "on its back":
an upright cheetah's pitch lies 5.6-6.6 standard deviations from their mean. This script
trains TRPO again for each transfer run with artefacts in STORE (its ``cloned_policy.pt``),
under the run's own configuration and seeds, each ``--modes`` of:

- ``clone``: both, as the run did (its curve must be the stored one: a check of the script);
- ``weights``: the clone's weights and log std, a fresh normaliser (sb3's: mean 0, variance 1),
  which is what ``transfer.observation_statistics: fresh`` does;
- ``statistics``: TRPO's own initial weights (the run's learner seed) with the clone's log std,
  the normaliser set to the clone's statistics.

Per run and mode it prints the first and last evaluation returns, the median of the last 3,
and the gait of the last evaluation (the task's rule on each deterministic episode; the run's
gait is the one more than half of them show), as a Markdown table, and writes one JSON line
per row to ``--out`` (default: stdout only). One mode of one run costs about as much as TRPO
from scratch (170-320 CPU-seconds for 300k steps here).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

from mbtrpo.core.learner import build_trpo, train, warm_start
from mbtrpo.core.transfer import ClonedPolicy
from mbtrpo.report.gaits import majority_gait
from mbtrpo.results.store import ResultStore
from mbtrpo.run.artifacts import load_run
from mbtrpo.run.seeds import Seeds

MODES = ("clone", "weights", "statistics")


def trained(store: str, run_id: str, mode: str, timesteps: int | None) -> dict[str, Any]:
    """TRPO of ``run_id`` trained again, warm-started as ``mode`` says, for ``timesteps`` learner
    steps (None: the run's); its evaluations."""
    torch.set_num_threads(1)
    run = load_run(store, run_id)
    config, task = run.config, run.task
    if timesteps is not None:
        learner = config.learner.model_copy(update={"timesteps": timesteps})
        config = config.model_copy(update={"learner": learner})
    if run.cloned_policy is None or run.cloned_statistics is None:
        raise SystemExit(f"run {run_id} kept no clone (not a transfer run)")
    if config.learner.critic_pretraining:  # its critic was fitted to the teacher's returns
        raise SystemExit(f"run {run_id} pre-trained its critic: this script does not replay it")
    cloned = ClonedPolicy(run.cloned_policy, run.cloned_statistics, [], 0)
    seeds = Seeds.of(config.seed)
    model = build_trpo(task, config.learner, seeds.learner, config.transfer.log_std)
    env = model.get_env()
    if mode in ("clone", "weights"):  # weights: transfer.observation_statistics fresh
        warm_start(model, cloned, "teacher" if mode == "clone" else "fresh")
    if isinstance(env, VecNormalize):
        if mode == "statistics":  # TRPO's own weights, the clone's normaliser
            statistics = env.obs_rms  # as warm_start sets it, without the clone's weights
            assert isinstance(statistics, RunningMeanStd)
            statistics.mean = cloned.statistics.mean.double().numpy().copy()
            statistics.var = cloned.statistics.var.double().numpy().copy()
            statistics.count = float(cloned.statistics.count)
    elif mode != "clone":
        raise SystemExit(f"run {run_id} normalises no observations: mode {mode} is the clone's")
    started = time.process_time()
    result = train(model, task, config.learner, seeds.evaluation)
    if env is not None:
        env.close()
    returns = [e.return_mean for e in result.evaluations]
    last = result.evaluations[-1]
    gaits = Counter(
        str(task.gait(json.loads(p["behaviour"]))) if task.gait and p["behaviour"] else "unknown"
        for p in last.played
        if p["protocol"] == "deterministic"
    )
    return {
        "run_id": run_id,
        "method": config.method,
        "seed": config.seed,
        "mode": mode,
        "first_return": returns[0],
        "final_return": returns[-1],
        "asymptote": float(np.median(returns[-3:])),
        "gait": majority_gait(gaits) if task.gait is not None else "unknown",  # no gait rule
        "episodes": dict(gaits),
        "returns": returns,
        "cpu_s": round(time.process_time() - started, 1),
    }


def stored_returns(store: str, run_id: str) -> list[float]:
    """The stored run's deterministic evaluation returns, in order."""
    curves = ResultStore.open(store, create=False).read("curves")
    learner = curves[(curves["run_id"] == run_id) & (curves["stage"] == "learner")]
    return [float(v) for v in learner.sort_values("learner_samples")["eval_return_mean"]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store")
    parser.add_argument("run_ids", nargs="+")
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    parser.add_argument("--out", type=Path, help="append one JSON line per row here")
    parser.add_argument(
        "--timesteps", type=int, help="learner steps (default: the run's; fewer: a quick check)"
    )
    args = parser.parse_args()
    rows = []
    for run_id in args.run_ids:
        for mode in args.modes:
            row = trained(args.store, run_id, mode, args.timesteps)
            if mode == "clone":  # the stored curve's first evaluations, as many as trained
                stored = stored_returns(args.store, run_id)[: len(row["returns"])]
                row["same_as_stored"] = len(stored) == len(row["returns"]) and all(
                    math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)
                    for a, b in zip(stored, row["returns"], strict=True)
                )
            rows.append(row)
            line = json.dumps(row)
            print(line, file=sys.stderr, flush=True)
            if args.out is not None:
                with args.out.open("a") as file:
                    file.write(line + "\n")
    print("| run | method | seed | warm start | first | final | median of last 3 | gait |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        check = {True: " (= stored)", False: " (differs from stored)"}.get(r.get("same_as_stored"))
        print(
            f"| {r['run_id']} | {r['method']} | {r['seed']} | {r['mode']}{check or ''} "
            f"| {r['first_return']:.1f} | {r['final_return']:.1f} | {r['asymptote']:.1f} "
            f"| {r['gait']} ({', '.join(f'{k} {v}' for k, v in r['episodes'].items())}) |"
        )


if __name__ == "__main__":
    main()
