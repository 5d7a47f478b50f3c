"""MPC planners over a learned dynamics model, batched over the whole population of sequences.

Both planners score action sequences by rolling them through the model (one batched model call
per horizon step for all sequences) and summing the task's reward on the predicted transitions
(paper Equation 3). Only the first action of the chosen sequence is executed (MPC). The teacher
hands them the model's planning form (:mod:`mbtrpo.core.planning_model`); sequences are drawn on the
device of the action bounds, so that sampling happens where the model runs.

- :class:`RandomShootingPlanner`: Nagabandi et al. (2017), K=400, H=10.
- :class:`EffectiveActionPlanner`: the paper's Algorithm 1. K=100 sequences first; while the best
  sequence's first action is not *effective* (its predicted reward is not > 0, Equation 5) and
  fewer than Y=30 re-plans happened, v=10 new sequences join the pool and the best is chosen
  again. Only the new sequences are evaluated; earlier results are kept. With
  ``replanning: fresh`` (line 14 read literally) re-plan i draws a new set of K + i·v
  sequences instead (:func:`choose_fresh`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, Literal, TypeVar

import torch
from torch import Tensor

from mbtrpo.config.sections import EffectiveActionConfig, RandomShootingConfig
from mbtrpo.types import BatchedReward, LabelSettings, NextStateModel, Plan

ConstantsT = TypeVar("ConstantsT", RandomShootingConfig, EffectiveActionConfig)


def sample_sequences(
    count: int, horizon: int, low: Tensor, high: Tensor, generator: torch.Generator
) -> Tensor:
    """``count`` action sequences uniform in the box [low, high]: shape [count, horizon, A].

    Drawn on ``low``'s device, from ``generator`` (which must live on that device).
    """
    unit = torch.rand((count, horizon, low.shape[0]), generator=generator, device=low.device)
    return unit.mul_(high - low).add_(low)


@torch.inference_mode()
def evaluate_sequences(
    model: NextStateModel, reward: BatchedReward, state: Tensor, sequences: Tensor
) -> tuple[Tensor, Tensor]:
    """Roll ``sequences[N, H, A]`` from ``state[S]`` through ``model``.

    Returns ``(returns[N], first_rewards[N])``: the predicted sum of rewards over the horizon and
    the predicted reward of each sequence's first action. One model call per horizon step.
    """
    count, horizon, _ = sequences.shape
    states = state.expand(count, -1)
    first_rewards = torch.empty(0)
    returns = torch.zeros(count, dtype=state.dtype, device=state.device)
    for step in range(horizon):
        actions = sequences[:, step]
        next_states = model.predict_next(states, actions)
        rewards = reward(states, actions, next_states)
        if step == 0:
            first_rewards = rewards
        returns += rewards
        states = next_states
    return returns, first_rewards


@torch.inference_mode()
def denoised_labels(
    first_actions: Tensor, returns: Tensor, settings: LabelSettings
) -> tuple[Tensor, Tensor]:
    """The plan's denoised labels from the sequences a plan considered.

    ``first_actions[N, A]`` and ``returns[N]`` (predicted) -> ``(top_k[A], weighted[A])``: the
    mean first action of the ``settings.top_k`` best sequences, and Σ w_i a_i with
    w ∝ exp((R_i − max R) / (τ · std R)) (MPPI's weighting; uniform when all returns are equal).
    The executed action is one sequence's first action, so mostly that sequence's random draw;
    these average the draws the model found good. Costs one top-k and one softmax over N.
    """
    k = min(settings.top_k, int(returns.shape[0]))
    top_k = first_actions[returns.topk(k).indices].mean(dim=0)
    spread = returns.std(correction=0) if returns.shape[0] > 1 else returns.new_zeros(())
    scale = settings.temperature * spread.clamp_min(1e-12)
    weights = torch.softmax((returns - returns.max()) / scale, dim=0)
    weighted = weights @ first_actions
    return top_k, weighted


class _ShootingPlanner(Generic[ConstantsT]):
    """What both planners hold: the model, the reward, the action box, their constants and
    their random stream.

    Args:
        model: the planning form of the dynamics model.
        reward: the task's batched reward.
        action_low, action_high: the action box, shape [A] each, on the model's device.
        config: the planner's constants (its config section).
        generator: draws the sequences; lives on that device too.
        labels: when given, every plan also carries its denoised labels
            (:func:`denoised_labels` over the sequences the choice considered).
    """

    def __init__(
        self,
        model: NextStateModel,
        reward: BatchedReward,
        action_low: Tensor,
        action_high: Tensor,
        config: ConstantsT,
        generator: torch.Generator,
        labels: LabelSettings | None = None,
    ) -> None:
        self.model = model
        self.reward = reward
        self.low = action_low
        self.high = action_high
        self.config: ConstantsT = config
        self.generator = generator
        self.labels = labels

    def _plan(
        self,
        action: Tensor,
        predicted_return: float,
        first_reward: float,
        replans: int,
        considered: Callable[[], tuple[Tensor, Tensor]],
    ) -> Plan:
        """The :class:`Plan`, with its labels over ``considered()`` = (first actions [N, A],
        returns [N]) when the planner records labels (only then is it called)."""
        if self.labels is None:
            return Plan(action, predicted_return, first_reward, replans)
        top_k, weighted = denoised_labels(*considered(), self.labels)
        return Plan(action, predicted_return, first_reward, replans, top_k, weighted)


class RandomShootingPlanner(_ShootingPlanner[RandomShootingConfig]):
    """Random shooting: K uniform sequences, execute the first action of the best one."""

    def plan(self, state: Tensor) -> Plan:
        sequences = sample_sequences(
            self.config.num_sequences, self.config.horizon, self.low, self.high, self.generator
        )
        returns, first_rewards = evaluate_sequences(self.model, self.reward, state, sequences)
        best = int(returns.argmax())
        return self._plan(
            sequences[best, 0],
            float(returns[best]),
            float(first_rewards[best]),
            0,
            lambda: (sequences[:, 0], returns),
        )


def choose_from_evaluated_pool(
    returns: Tensor, first_rewards: Tensor, initial: int, added: int, max_replans: int
) -> tuple[int, int]:
    """Algorithm 1's choice, given every sequence of the pool already evaluated.

    The pool is ordered as drawn: the first ``initial`` sequences, then ``added`` more per
    re-plan. Re-plan i sees the prefix of length ``initial + i * added``. Returns
    ``(index of the chosen sequence, re-plans taken)``. This is the reference that the
    incremental planner must match exactly.
    """
    for replans in range(max_replans + 1):
        prefix = initial + replans * added
        best = int(returns[:prefix].argmax())
        if float(first_rewards[best]) > 0.0:
            return best, replans
    return int(returns[: initial + max_replans * added].argmax()), max_replans


def fresh_set_offsets(initial: int, added: int, max_replans: int) -> list[tuple[int, int]]:
    """``(start, stop)`` of each fresh set in a state's draw: set i holds K + i·v sequences."""
    offsets, start = [], 0
    for replan in range(max_replans + 1):
        stop = start + initial + replan * added
        offsets.append((start, stop))
        start = stop
    return offsets


def choose_fresh(
    returns: Tensor, first_rewards: Tensor, initial: int, added: int, max_replans: int
) -> tuple[int, int]:
    """Algorithm 1 read literally, given every fresh set of the state already evaluated.

    ``returns`` and ``first_rewards`` hold the Y + 1 sets one after the other
    (:func:`fresh_set_offsets`). Re-plan i looks at set i alone: when its best sequence's first
    action is effective (Equation 5) that sequence is applied; otherwise the best sequence of
    all sets seen so far is kept, and after Y re-plans it is applied. Returns ``(index of the
    chosen sequence, re-plans taken)``: the reference the planner must match exactly.
    """
    best, best_return = -1, -float("inf")
    for replans, (start, stop) in enumerate(fresh_set_offsets(initial, added, max_replans)):
        candidate = start + int(returns[start:stop].argmax())
        if float(first_rewards[candidate]) > 0.0:
            return candidate, replans
        if float(returns[candidate]) > best_return:
            best, best_return = candidate, float(returns[candidate])
    return best, max_replans


Evaluation = Literal["incremental", "chunked", "whole"]
"""How the effective-action planner evaluates its pool (the choice is the same for all three)."""


class EffectiveActionPlanner(_ShootingPlanner[EffectiveActionConfig]):
    """The paper's effective-action planner (Algorithm 1).

    The whole pool of K + Y·v sequences of a state is drawn up front, so that the random
    numbers consumed do not depend on how many re-plans happen. Re-plan i chooses the best of the
    pool's first K + i·v sequences; its choice and re-plan count are those of
    :func:`choose_from_evaluated_pool`, however the pool is evaluated:

    - ``"incremental"``: the first K at once, then exactly the v new sequences per re-plan
      (Algorithm 1 read literally: H model calls per re-plan);
    - ``"chunked"`` (default): the first K, then, when re-planning is needed, chunks that double
      (v, v, 2v, 4v, ... new sequences), so that Y re-plans cost about log2(Y) rounds of H calls
      while at most twice the needed sequences are evaluated;
    - ``"whole"``: the whole pool in one call, then the prefix scan.
    """

    def __init__(
        self,
        model: NextStateModel,
        reward: BatchedReward,
        action_low: Tensor,
        action_high: Tensor,
        config: EffectiveActionConfig,
        generator: torch.Generator,
        evaluation: Evaluation = "chunked",
        labels: LabelSettings | None = None,
    ) -> None:
        super().__init__(model, reward, action_low, action_high, config, generator, labels)
        self.evaluation = evaluation
        self.pool_size = config.sequences_per_state()
        # Preallocated once: the pool's predicted returns and first rewards, refilled per plan.
        self._returns = torch.empty(self.pool_size, device=action_low.device)
        self._first_rewards = torch.empty(self.pool_size, device=action_low.device)

    def plan(self, state: Tensor) -> Plan:
        config = self.config
        initial, added = config.initial_sequences, config.added_sequences
        pool = sample_sequences(self.pool_size, config.horizon, self.low, self.high, self.generator)
        if config.replanning == "fresh":
            return self._plan_fresh(state, pool)
        if self.evaluation == "whole":
            returns, first_rewards = evaluate_sequences(self.model, self.reward, state, pool)
            best, replans = choose_from_evaluated_pool(
                returns, first_rewards, initial, added, config.max_replans
            )
            considered = initial + replans * added
            return self._plan(
                pool[best, 0],
                float(returns[best]),
                float(first_rewards[best]),
                replans,
                lambda: (pool[:considered, 0], returns[:considered]),
            )

        returns, first_rewards = self._returns, self._first_rewards
        returns[:initial], first_rewards[:initial] = evaluate_sequences(
            self.model, self.reward, state, pool[:initial]
        )
        evaluated = initial
        best = int(returns[:initial].argmax())
        best_return, best_first = float(returns[best]), float(first_rewards[best])
        replans = 0
        while not best_first > 0.0 and replans < config.max_replans:
            start = initial + replans * added
            if start + added > evaluated:
                chunk = (
                    added if self.evaluation == "incremental" else max(added, evaluated - initial)
                )
                stop = min(self.pool_size, evaluated + chunk)
                returns[evaluated:stop], first_rewards[evaluated:stop] = evaluate_sequences(
                    self.model, self.reward, state, pool[evaluated:stop]
                )
                evaluated = stop
            candidate = start + int(returns[start : start + added].argmax())
            # Strictly greater: on a tie the earlier sequence stays best, as argmax over the
            # whole prefix would choose.
            if float(returns[candidate]) > best_return:
                best = candidate
                best_return, best_first = float(returns[best]), float(first_rewards[best])
            replans += 1
        # The labels summarise the prefix the choice looked at (the same for every evaluation
        # mode), not the extra sequences a chunk may have evaluated.
        considered = initial + replans * added
        return self._plan(
            pool[best, 0],
            best_return,
            best_first,
            replans,
            lambda: (pool[:considered, 0], returns[:considered]),
        )

    def _plan_fresh(self, state: Tensor, sets: Tensor) -> Plan:
        """The literal reading: set i (drawn with the others up front, so that the random
        numbers consumed do not depend on the re-plans) is evaluated only when re-plan i
        happens, in one batched call per horizon step; its choice is :func:`choose_fresh`'s."""
        config = self.config
        offsets = fresh_set_offsets(
            config.initial_sequences, config.added_sequences, config.max_replans
        )
        best, best_return, best_first = -1, -float("inf"), 0.0
        seen: list[Tensor] = []  # the returns of the sets evaluated so far, for the labels

        def considered() -> tuple[Tensor, Tensor]:
            return sets[: offsets[len(seen) - 1][1], 0], torch.cat(seen)

        for replans, (start, stop) in enumerate(offsets):
            returns, first_rewards = evaluate_sequences(
                self.model, self.reward, state, sets[start:stop]
            )
            seen.append(returns)
            index = int(returns.argmax())
            candidate_return, candidate_first = float(returns[index]), float(first_rewards[index])
            if candidate_first > 0.0:
                return self._plan(
                    sets[start + index, 0],
                    candidate_return,
                    candidate_first,
                    replans,
                    considered,
                )
            if candidate_return > best_return:
                best, best_return, best_first = start + index, candidate_return, candidate_first
        return self._plan(
            sets[best, 0],
            best_return,
            best_first,
            config.max_replans,
            considered,
        )
