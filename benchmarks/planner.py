"""Cost of planning against the hardware floor, on the default 2x500 dynamics model, H=10.

In one process and one run, on a model trained on real random transitions of the task
(``--task``: pothole, 3000 samples; halfcheetah, 5000 samples of HalfCheetah-v5 with its
18-entry states; 60 passes):
  (a) floor: H chained batched forward passes of the bare model on K=400 inputs;
  (b) one random-shooting plan at K=400 through the real planner;
  (c) the effective-action planner's mean cost per real step over an epoch of real steps
      (``--steps``), with its mean re-plans per step (default chunked evaluation; the literal
      incremental evaluation is measured on the same states too), and what bounds it: its
      model calls, rows and time inside the model per step (replayed on the same states; the
      fresh-set reading's too), and the cost of one model call at 10, 100 and 400 rows;
  (d) the same states planned by a naive effective-action planner that re-evaluates the whole
      pool K + v*i at every re-plan.
The planners call the model's planning form (mbtrpo.core.planning_model: normalisation folded into
the layers), as the teacher does; (b) is also measured through the unfolded module, and (b) and
(c) with int8 hidden layers, with the share of states where int8 picks float32's sequence, and
what ``planning_precision: auto`` decides here.
The last line is a JSON object with the task, the CPU (model and vector extensions), floor_ms,
rs_plan_ms, eff_ms_per_step, eff_replans_per_step, fresh_ms_per_step and
fresh_replans_per_step (the literal fresh-set reading of Algorithm 1), naive_eff_ms_per_step and
the ratios ratio_rs_over_floor (b/a), ratio_eff_over_rs (c/b) and ratio_naive_over_eff (d/c),
plus the int8 figures.

    python benchmarks/planner.py [--task pothole|halfcheetah] [--repeats 200] [--threads 1]
        [--steps 512] [--clock wall|cpu]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mbtrpo.config.sections import DynamicsConfig, EffectiveActionConfig, RandomShootingConfig
from mbtrpo.core.data import collect_random
from mbtrpo.core.dynamics import DeltaDynamicsModel, fit
from mbtrpo.core.planners import (
    EffectiveActionPlanner,
    NextStateModel,
    Plan,
    RandomShootingPlanner,
    evaluate_sequences,
    sample_sequences,
)
from mbtrpo.core.planning_model import PlanningModel, choose_precision
from mbtrpo.provenance import cpu_description
from mbtrpo.tasks import make_task
from mbtrpo.types import BatchedReward as RewardFn

CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}
"""``wall``: elapsed time (an otherwise idle machine); ``cpu``: this thread's CPU time, which a
busy shared machine does not inflate by descheduling (one torch thread runs its kernels on the
calling thread; a busy sibling hyperthread still slows them somewhat)."""
_now = time.perf_counter

DEFAULT_SAMPLES = {"pothole": 3000, "halfcheetah": 5000}
"""Random transitions the benchmark's model is trained on (a short fit: this is a speed
benchmark; the teacher's HalfCheetah model sees 50,000)."""


class NaiveEffectiveActionPlanner(EffectiveActionPlanner):
    """Algorithm 1 read naively: every re-plan evaluates the whole grown pool again."""

    def plan(self, state: torch.Tensor) -> Plan:
        config = self.config
        pool = sample_sequences(self.pool_size, config.horizon, self.low, self.high, self.generator)
        replans = 0
        while True:
            size = config.initial_sequences + replans * config.added_sequences
            returns, first = evaluate_sequences(self.model, self.reward, state, pool[:size])
            best = int(returns.argmax())
            if float(first[best]) > 0.0 or replans == config.max_replans:
                return Plan(pool[best, 0], float(returns[best]), float(first[best]), replans)
            replans += 1


class CountingModel:
    """A model that counts its calls, their rows and the seconds spent inside it."""

    def __init__(self, model: NextStateModel) -> None:
        self.model = model
        self.calls = 0
        self.rows = 0
        self.seconds = 0.0

    def predict_next(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        started = _now()
        predicted = self.model.predict_next(state, action)
        self.seconds += _now() - started
        self.calls += 1
        self.rows += state.shape[0]
        return predicted


def _ms(seconds: float, count: int) -> float:
    return 1000.0 * seconds / count


def _rs_plan_ms(
    model: NextStateModel,
    reward: RewardFn,
    repeats: int,
    low: torch.Tensor,
    high: torch.Tensor,
    state: torch.Tensor,
) -> float:
    """Mean ms of one random-shooting plan (K=400, H=10) from a fixed state."""
    planner = RandomShootingPlanner(
        model, reward, low, high, RandomShootingConfig(), torch.Generator().manual_seed(1)
    )
    for _ in range(20):
        planner.plan(state)
    started = _now()
    for _ in range(repeats):
        planner.plan(state)
    return _ms(_now() - started, repeats)


def _eff_epoch(
    model: NextStateModel,
    reward: RewardFn,
    env: Any,
    steps: int,
    low: torch.Tensor,
    high: torch.Tensor,
    config: EffectiveActionConfig | None = None,
) -> tuple[float, list[int], list[torch.Tensor]]:
    """(ms per step, re-plans per step, states) of the effective-action planner over an epoch."""
    planner = EffectiveActionPlanner(
        model,
        reward,
        low,
        high,
        config or EffectiveActionConfig(),
        torch.Generator().manual_seed(2),
    )
    observation, _ = env.reset(seed=0)
    states, replans, planning = [], [], 0.0
    for _ in range(steps):
        state = torch.as_tensor(observation, dtype=torch.float32)
        started = _now()
        plan = planner.plan(state)
        planning += _now() - started
        states.append(state)
        replans.append(plan.replans)
        observation, _, terminated, truncated, _ = env.step(plan.action.numpy())
        if terminated or truncated:
            observation, _ = env.reset()
    return _ms(planning, steps), replans, states


def _eff_anatomy(
    model: NextStateModel,
    reward: RewardFn,
    states: list[torch.Tensor],
    low: torch.Tensor,
    high: torch.Tensor,
    config: EffectiveActionConfig,
    prefix: str,
) -> tuple[dict[str, float], list[int]]:
    """The effective-action planner replayed on ``states`` (the same pools: same seed) through
    a counting model: its model calls, rows and model time per step, and its re-plans."""
    counting = CountingModel(model)
    planner = EffectiveActionPlanner(
        counting, reward, low, high, config, torch.Generator().manual_seed(2)
    )
    started = _now()
    replans = [planner.plan(state).replans for state in states]
    total = _now() - started
    steps = len(states)
    return {
        f"{prefix}_model_calls_per_step": counting.calls / steps,
        f"{prefix}_rows_per_step": counting.rows / steps,
        f"{prefix}_model_ms_per_step": _ms(counting.seconds, steps),
        f"{prefix}_outside_model_ms_per_step": _ms(total - counting.seconds, steps),
    }, replans


def _call_ms(model: NextStateModel, state_dim: int, action_dim: int, rows: int) -> float:
    """Mean ms of one model call on ``rows`` rows (the per-call cost re-plans pay)."""
    states, actions = torch.randn(rows, state_dim), torch.rand(rows, action_dim)
    for _ in range(20):
        model.predict_next(states, actions)
    repeats = max(50, 20_000 // rows)
    started = _now()
    for _ in range(repeats):
        model.predict_next(states, actions)
    return _ms(_now() - started, repeats)


def _same_choice(
    exact: NextStateModel,
    approximate: NextStateModel,
    reward: RewardFn,
    states: list[torch.Tensor],
    low: torch.Tensor,
    high: torch.Tensor,
) -> float:
    """Share of ``states`` where both models pick the same of the same 400 sequences."""
    generator = torch.Generator().manual_seed(4)
    same = 0
    for state in states:
        sequences = sample_sequences(400, 10, low, high, generator)
        exact_returns, _ = evaluate_sequences(exact, reward, state, sequences)
        approximate_returns, _ = evaluate_sequences(approximate, reward, state, sequences)
        same += int(exact_returns.argmax()) == int(approximate_returns.argmax())
    return same / len(states)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=sorted(DEFAULT_SAMPLES), default="pothole")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=512)
    parser.add_argument("--samples", type=int, default=None, help="random transitions to fit")
    parser.add_argument("--fit-epochs", type=int, default=60)
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall")
    args = parser.parse_args()
    if args.clock == "cpu" and args.threads != 1:
        parser.error("--clock cpu measures one thread: use --threads 1")
    global _now
    _now = CLOCKS[args.clock]
    torch.set_num_threads(args.threads)

    task = make_task(args.task)
    env = task.make_env()
    samples = args.samples or DEFAULT_SAMPLES[args.task]
    data = collect_random(env, samples, seed=0)
    state_dim, action_dim = data.states.shape[1], data.actions.shape[1]
    torch.manual_seed(0)
    model = DeltaDynamicsModel(state_dim, action_dim, (500, 500))
    fit(
        model,
        data,
        DynamicsConfig(),
        epochs=args.fit_epochs,
        generator=torch.Generator().manual_seed(0),
    )
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    low = torch.as_tensor(space.low, dtype=torch.float32)
    high = torch.as_tensor(space.high, dtype=torch.float32)
    start, _ = env.reset(seed=0)
    # Pothole plans from a fixed mid-field state, as before; HalfCheetah from its first state.
    state = (
        torch.tensor([5.0, 5.0])
        if args.task == "pothole"
        else torch.as_tensor(start, dtype=torch.float32)
    )
    horizon, count = 10, 400

    # (a) the floor: the bare network, H chained calls on K inputs.
    inputs = torch.randn(count, state_dim + action_dim)
    with torch.inference_mode():
        for _ in range(20):
            model.network(inputs)
        started = _now()
        for _ in range(args.repeats):
            x = inputs
            for _ in range(horizon):
                x = torch.cat((model.network(x), x[:, state_dim:]), dim=1)
        floor_ms = _ms(_now() - started, args.repeats)

    # (b) one random-shooting plan, through the planning form and through the bare module.
    planning = PlanningModel(model)
    int8 = PlanningModel(model, "int8")
    rs_ms = _rs_plan_ms(planning, task.reward, args.repeats, low, high, state)
    module_rs_ms = _rs_plan_ms(model, task.reward, args.repeats, low, high, state)
    int8_rs_ms = _rs_plan_ms(int8, task.reward, args.repeats, low, high, state)

    # (c) the effective-action planner over an epoch of real steps; the states are kept for (d).
    eff_ms, replans, states = _eff_epoch(planning, task.reward, env, args.steps, low, high)
    int8_eff_ms, int8_replans, _ = _eff_epoch(int8, task.reward, env, args.steps, low, high)
    # The literal (fresh-set) reading of Algorithm 1 over an epoch of its own.
    fresh = EffectiveActionConfig(replanning="fresh")
    fresh_ms, fresh_replans, fresh_states = _eff_epoch(
        planning, task.reward, env, args.steps, low, high, fresh
    )
    same_choice = _same_choice(planning, int8, task.reward, states, low, high)
    # What bounds (c): its model calls replayed on the same states, and the cost of one call.
    anatomy, anatomy_replans = _eff_anatomy(
        planning, task.reward, states, low, high, EffectiveActionConfig(), "eff"
    )
    fresh_anatomy, fresh_anatomy_replans = _eff_anatomy(
        planning, task.reward, fresh_states, low, high, fresh, "fresh"
    )
    call_ms = {rows: _call_ms(planning, state_dim, action_dim, rows) for rows in (10, 100, 400)}

    # The literal incremental evaluation (v new sequences per re-plan) on the same states.
    incremental = EffectiveActionPlanner(
        planning,
        task.reward,
        low,
        high,
        EffectiveActionConfig(),
        torch.Generator().manual_seed(2),
        evaluation="incremental",
    )
    started = _now()
    incremental_replans = [incremental.plan(state).replans for state in states]
    incremental_ms = _ms(_now() - started, args.steps)

    # (d) the naive reading on the same states, drawing the same pools.
    naive = NaiveEffectiveActionPlanner(
        planning, task.reward, low, high, EffectiveActionConfig(), torch.Generator().manual_seed(2)
    )
    started = _now()
    naive_replans = [naive.plan(state).replans for state in states]
    naive_ms = _ms(_now() - started, args.steps)

    cpu = torch.device("cpu")
    auto_rs = choose_precision("auto", cpu, (500, 500), count, horizon)
    auto_eff = choose_precision(
        "auto", cpu, (500, 500), EffectiveActionConfig().initial_sequences, horizon
    )
    result = {
        "task": args.task,
        "cpu": cpu_description(),
        "torch": torch.__version__,
        "threads": args.threads,
        "clock": args.clock,
        "random_samples": samples,
        "fit_epochs": args.fit_epochs,
        "steps": args.steps,
        "floor_ms": floor_ms,
        "rs_plan_ms": rs_ms,
        "eff_ms_per_step": eff_ms,
        "eff_replans_per_step": float(np.mean(replans)),
        **anatomy,
        "call_ms_10_rows": call_ms[10],
        "call_ms_100_rows": call_ms[100],
        "call_ms_400_rows": call_ms[400],
        "fresh_ms_per_step": fresh_ms,
        "fresh_replans_per_step": float(np.mean(fresh_replans)),
        **fresh_anatomy,
        "fresh_same_replans": fresh_replans == fresh_anatomy_replans,
        "ratio_fresh_over_rs": fresh_ms / rs_ms,
        "incremental_eff_ms_per_step": incremental_ms,
        "naive_eff_ms_per_step": naive_ms,
        "same_replans": naive_replans == replans == incremental_replans == anatomy_replans,
        "ratio_rs_over_floor": rs_ms / floor_ms,
        "ratio_eff_over_rs": eff_ms / rs_ms,
        "ratio_naive_over_eff": naive_ms / eff_ms,
        "module_rs_plan_ms": module_rs_ms,
        "int8_rs_plan_ms": int8_rs_ms,
        "int8_eff_ms_per_step": int8_eff_ms,
        "int8_eff_replans_per_step": float(np.mean(int8_replans)),
        "int8_same_rs_choice": same_choice,
        "ratio_int8_rs_over_floor": int8_rs_ms / floor_ms,
        "ratio_int8_eff_over_rs": int8_eff_ms / rs_ms,
        "auto_rs_precision": auto_rs.precision,
        "auto_rs_reason": auto_rs.reason,
        "auto_eff_precision": auto_eff.precision,
        "auto_eff_reason": auto_eff.reason,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
