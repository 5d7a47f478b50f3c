"""The Pothole task: the environment's reward and predicates, batched in torch for the planners.

These functions restate :class:`~mbtrpo.tasks.pothole_env.PotholeEnv`'s reward on batches of
(possibly predicted) transitions; ``tests/test_pothole.py`` checks that both agree.
:meth:`PotholeRules.behaviour` describes one real episode (its collisions, and on which side it
passed the largest pothole).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from mbtrpo.environments import POTHOLE_ENV_ID
from mbtrpo.tasks.base import Task
from mbtrpo.tasks.pothole_env import COLLISION_PENALTY, WORLD_SIZE, PotholeLayout
from mbtrpo.tasks.pothole_options import PotholeOptions

ENV_ID = POTHOLE_ENV_ID


class PotholeRules:
    """Reward, collision and goal of a Pothole layout, as batched torch functions.

    All take ``state[B, 2]``, ``action[B, 2]``, ``next_state[B, 2]`` (position units) and return
    a tensor of shape ``[B]``. The planners call :meth:`reward` H times per plan, so the layout's
    tensors are cached per device and dtype and each call is a short chain of batched ops.
    """

    def __init__(self, layout: PotholeLayout, step_cost: float = 0.0) -> None:
        self.layout = layout
        self.step_cost = step_cost
        self._cache: dict[tuple[torch.device, torch.dtype], tuple[Tensor, Tensor, Tensor]] = {}

    def _tensors(self, like: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(goal[2], pothole centres[P, 2], squared radii[P]) on ``like``'s device and dtype."""
        key = (like.device, like.dtype)
        if key not in self._cache:
            goal = torch.tensor(self.layout.goal, device=like.device, dtype=like.dtype)
            holes = torch.tensor(self.layout.pothole_array(), device=like.device, dtype=like.dtype)
            self._cache[key] = (goal, holes[:, :2].contiguous(), holes[:, 2] ** 2)
        return self._cache[key]

    def wall_contact(self, state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
        """True where the step (action clipped to [-1, 1]) would leave the world."""
        unclipped = state + action.clamp(-1.0, 1.0)
        return ((unclipped < 0.0) | (unclipped > WORLD_SIZE)).any(dim=-1)

    def pothole(self, state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
        """True where the next position lies strictly inside a pothole."""
        _, centres, squared_radii = self._tensors(next_state)
        offsets = next_state.unsqueeze(-2) - centres  # [B, P, 2]
        inside: Tensor = offsets.square().sum(dim=-1) < squared_radii
        return inside.any(dim=-1)

    def collision(self, state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
        """Wall contact or pothole entry: the paper's collision (Figure 7)."""
        return self.wall_contact(state, action, next_state) | self.pothole(
            state, action, next_state
        )

    def goal(self, state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
        """True where the next position lies within the goal disc."""
        goal, _, _ = self._tensors(next_state)
        distance: Tensor = torch.linalg.vector_norm(next_state - goal, dim=-1)
        return distance <= self.layout.goal_radius

    def behaviour(self, states: Tensor, actions: Tensor, next_states: Tensor) -> dict[str, float]:
        """How one episode went, from its T transitions in order ([T, 2] each, position units).

        - ``pothole_steps``: steps whose next position lies inside a pothole (:meth:`pothole`);
        - ``wall_contacts``: steps that touched the wall (:meth:`wall_contact`);
        - ``large_pothole_side``: on which side the path passed the largest pothole (the first
          of the layout's largest radius). With ``u`` the unit vector from the start to the
          goal and ``c`` that pothole's centre, take the first step ``t`` whose next position
          ``p = next_states[t]`` has come as far along the start→goal line as the centre,
          ``(p − start)·u >= (c − start)·u``. The value is +1.0 when ``p`` lies to the left of
          the line through ``c`` along ``u`` (``u × (p − c) > 0``: for the default layout,
          above the diagonal, y > x), −1.0 to the right (below, y < x), 0.0 when ``p`` is
          inside that pothole (the path went through it) or exactly on that line, and NaN
          when no step gets that far (or the layout has no pothole, or its goal is its start).
        """
        return {
            "pothole_steps": float(self.pothole(states, actions, next_states).sum().item()),
            "wall_contacts": float(self.wall_contact(states, actions, next_states).sum().item()),
            "large_pothole_side": self._large_pothole_side(next_states),
        }

    def _large_pothole_side(self, next_states: Tensor) -> float:
        """``large_pothole_side`` of :meth:`behaviour` for the positions ``next_states[T, 2]``."""
        holes = self.layout.pothole_array().astype(np.float64)
        if len(holes) == 0:
            return math.nan
        # In float64, so that a position near the line gets its side from its coordinates
        # rather than from rounding in the cross product.
        x, y, radius = holes[int(np.argmax(holes[:, 2]))]  # argmax: the first of equal radii
        start = np.asarray(self.layout.start, dtype=np.float64)
        direction = np.asarray(self.layout.goal, dtype=np.float64) - start
        length = float(np.linalg.norm(direction))
        if length == 0.0:  # a layout made in code may put the goal on the start: no line
            return math.nan
        direction /= length
        centre = np.array([x, y])
        positions = next_states.detach().cpu().double().numpy()
        passed = np.flatnonzero((positions - start) @ direction >= (centre - start) @ direction)
        if len(passed) == 0:
            return math.nan
        offset = positions[passed[0]] - centre
        if offset @ offset < radius**2:  # strictly inside, as :meth:`pothole` counts it
            return 0.0
        return float(np.sign(direction[0] * offset[1] - direction[1] * offset[0]))

    def reward(self, state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
        """Progress toward the goal, minus the step cost, minus 100 per wall contact and per
        pothole entry."""
        goal, _, _ = self._tensors(next_state)
        before = torch.linalg.vector_norm(state - goal, dim=-1)
        after = torch.linalg.vector_norm(next_state - goal, dim=-1)
        penalties = self.wall_contact(state, action, next_state).to(after.dtype)
        penalties.add_(self.pothole(state, action, next_state))  # 0, 1 or 2 per row
        reward: Tensor = (before - after).sub_(penalties, alpha=COLLISION_PENALTY)
        if self.step_cost:  # skipped at 0 so that the default reading's rounding is unchanged
            reward.sub_(self.step_cost)
        return reward


def pothole_task(options: PotholeOptions | PotholeLayout | None = None) -> Task:
    """The Pothole task for ``task_options`` (or a layout; the default layout when None)."""
    if isinstance(options, PotholeLayout):
        layout, step_cost = options, 0.0
    else:
        options = options if options is not None else PotholeOptions()
        layout, step_cost = options.pothole_layout(), options.step_cost
    rules = PotholeRules(layout, step_cost)
    env_kwargs: dict[str, object] = {"layout": layout}
    if step_cost:
        env_kwargs["step_cost"] = step_cost
    return Task(
        name="pothole",
        env_id=ENV_ID,
        env_kwargs=env_kwargs,
        reward=rules.reward,
        collision=rules.collision,
        goal=rules.goal,
        pretrain_samples=3000,
        transfer_samples=10_000,
        behaviour=rules.behaviour,
        behaviour_names=("pothole_steps", "wall_contacts", "large_pothole_side"),
    )
