"""The benchmarks' common set-up: both planners on an untrained default dynamics model, and the
state they plan from (``planner_labels.py`` and ``transfer_cost.py`` time these).

A plan's cost does not depend on the model's weights, so an untrained 2x500 model (seeded, so
that every run plans the same sequences) stands in for a teacher's. Not a benchmark itself.
"""

from __future__ import annotations

import gymnasium as gym
import torch

from mbtrpo.config.sections import EffectiveActionConfig, RandomShootingConfig
from mbtrpo.core.dynamics import DeltaDynamicsModel
from mbtrpo.core.planners import EffectiveActionPlanner, RandomShootingPlanner
from mbtrpo.core.planning_model import PlanningModel
from mbtrpo.tasks import make_task
from mbtrpo.types import LabelSettings


class UntrainedSetup:
    """A reset state of ``task_name`` (its environment's seed 0) and the default 2x500 model,
    built once; :meth:`planners` makes planners on it."""

    def __init__(self, task_name: str) -> None:
        self.task = make_task(task_name)
        env = self.task.make_env()
        space = env.action_space
        assert isinstance(space, gym.spaces.Box)
        state, _ = env.reset(seed=0)
        env.close()
        self.low = torch.as_tensor(space.low, dtype=torch.float32)
        self.high = torch.as_tensor(space.high, dtype=torch.float32)
        torch.manual_seed(0)
        network = DeltaDynamicsModel(len(state), len(self.low), (500, 500))
        self.model = PlanningModel(network, "float32")
        self.observation = torch.as_tensor(state, dtype=torch.float32)
        """The state every plan starts from: [state_dim]."""

    def planners(
        self, labels: LabelSettings | None = None
    ) -> dict[str, RandomShootingPlanner | EffectiveActionPlanner]:
        """Random shooting (K=400) and the effective-action planner (pool reading), each at
        its default constants and its own generator seeded 1, recording ``labels`` (None:
        none)."""
        task = self.task
        return {
            "random_shooting": RandomShootingPlanner(
                self.model,
                task.reward,
                self.low,
                self.high,
                RandomShootingConfig(),
                torch.Generator().manual_seed(1),
                labels,
            ),
            "effective_action": EffectiveActionPlanner(
                self.model,
                task.reward,
                self.low,
                self.high,
                EffectiveActionConfig(),
                torch.Generator().manual_seed(1),
                labels=labels,
            ),
        }
