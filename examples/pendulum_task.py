"""Example: plug a gymnasium environment into mbtrpo as a new task, with no library change.

Gymnasium's Pendulum-v1 observes (cos θ, sin θ, θ̇) and rewards
-(θ² + 0.1·θ̇² + 0.001·u²), computed from the state *before* the step and the torque u clipped
to [-2, 2]. Restated as a batched torch function of (state, action, next_state), that is all a
planner needs. Run it with:

    python examples/pendulum_task.py          # registers the task, then a short teacher run
"""

import torch
from torch import Tensor

from mbtrpo.tasks import Task, register_task


def pendulum_reward(state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
    """Pendulum-v1's reward for batches: state[B, 3], action[B, 1] -> [B]."""
    theta = torch.atan2(state[:, 1], state[:, 0])  # already in [-π, π]
    torque = action[:, 0].clamp(-2.0, 2.0)
    return -(theta**2 + 0.1 * state[:, 2] ** 2 + 0.001 * torque**2)


def pendulum_task() -> Task:
    # Pendulum has no collisions and no goal: those metrics stay at zero.
    return Task(
        name="pendulum", env_id="Pendulum-v1", reward=pendulum_reward, pretrain_samples=2000
    )


register_task("pendulum", pendulum_task)

if __name__ == "__main__":
    from mbtrpo.cli import main

    raise SystemExit(
        main(
            [
                "run",
                "--task",
                "pendulum",
                "--method",
                "eff-planner",
                "--epochs",
                "3",
                "--set",
                "teacher.steps_per_epoch=200",
                "--out",
                "results/pendulum",
            ]
        )
    )
