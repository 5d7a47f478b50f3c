"""What the transfer stage costs per unit, for the dry run (``mbtrpo/sweep/estimate.py``).

In one process, one thread, measured as CPU time of this thread:

- **behaviour cloning**: :func:`mbtrpo.core.transfer.clone_behaviour` on random pairs of the
  task's sizes (state and action dimensions, the learner's default 64x64 policy), seconds per
  trained pair (the held-out tenth not counted; its validation pass is) and epoch at batch 128,
  256 (the default) and 512 (the Nagabandi preset), after one warm-up fit (the process's first
  fit costs about five times as much);
- **DAgger's labels**: one plan of each planner (random shooting at K=400; the effective-action
  planner, pool reading) from a state of the task, on the default 2x500 dynamics model
  (untrained: a plan's cost does not depend on the weights; the effective-action planner
  re-plans more or less often on a trained model), milliseconds per plan.

The last line is a JSON object with the CPU and every figure; ``mbtrpo/sweep/estimate.py``'s
defaults cite it.

    python benchmarks/transfer_cost.py [--task halfcheetah|pothole] [--pairs 20000] [--epochs 5]
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from untrained_planners import UntrainedSetup

from mbtrpo.config.sections import LearnerConfig, TransferConfig
from mbtrpo.core.transfer import clone_behaviour
from mbtrpo.provenance import cpu_description
from mbtrpo.tasks import make_task


def cloning_seconds(states: int, actions: int, pairs: int, epochs: int, batch: int) -> float:
    """CPU seconds per *trained* pair and epoch of behaviour cloning at ``batch`` (the
    held-out share's validation pass included), as the dry run counts them."""
    generator = torch.Generator().manual_seed(0)
    inputs = torch.randn(pairs, states, generator=generator)
    labels = torch.rand(pairs, actions, generator=generator) * 2 - 1
    config = TransferConfig(epochs=epochs, batch_size=batch)
    hidden = tuple(LearnerConfig().net_arch)
    started = time.thread_time()
    clone_behaviour(inputs, labels, hidden, config, torch.Generator().manual_seed(1))
    trained = pairs - round(config.validation_fraction * pairs)
    return (time.thread_time() - started) / (trained * epochs)


def plan_milliseconds(task_name: str, repeats: int) -> dict[str, float]:
    """CPU milliseconds per plan of each planner from a reset state of the task."""
    setup = UntrainedSetup(task_name)
    planners = setup.planners()
    spent = dict.fromkeys(planners, 0.0)
    for _ in range(repeats):
        for name, planner in planners.items():  # alternating: both see the same machine load
            started = time.thread_time()
            planner.plan(setup.observation)
            spent[name] += time.thread_time() - started
    return {name: 1000 * seconds / repeats for name, seconds in spent.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="halfcheetah")
    parser.add_argument("--pairs", type=int, default=20_000)
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=100)
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = make_task(args.task).make_env()
    assert env.observation_space.shape is not None and env.action_space.shape is not None
    states, actions = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    result: dict[str, object] = {"task": args.task, "cpu": cpu_description()}
    cloning_seconds(states, actions, args.pairs, 1, 256)  # warm-up: the first fit costs 5x more
    for batch in (128, 256, 512):
        seconds = cloning_seconds(states, actions, args.pairs, args.epochs, batch)
        result[f"cloning_us_per_pair_epoch_batch{batch}"] = round(1e6 * seconds, 4)
        print(f"behaviour cloning, batch {batch}: {1e6 * seconds:.3f} µs per pair and epoch")
    for name, ms in plan_milliseconds(args.task, args.repeats).items():
        result[f"{name}_ms_per_plan"] = round(ms, 3)
        print(f"{name}: {ms:.3f} ms per plan")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
