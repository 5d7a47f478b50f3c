"""The HalfCheetah task: its batched reward is the environment's own."""

import numpy as np
import torch

from mbtrpo.tasks import make_task


def test_batched_reward_agrees_with_halfcheetah_v5() -> None:
    task = make_task("halfcheetah")
    assert task.pretrain_samples == 50_000
    env = task.make_env()
    assert env.observation_space.shape == (18,)
    rng = np.random.default_rng(0)
    state, _ = env.reset(seed=0)
    rows = []
    for _ in range(400):
        action = rng.uniform(-1, 1, size=6).astype(np.float32)
        next_state, reward, _, _, info = env.step(action)
        assert next_state[17] == info["x_velocity"]
        rows.append((state, action, next_state, reward))
        state = next_state
    states, actions, next_states = (
        torch.tensor(np.array([row[i] for row in rows]), dtype=torch.float32) for i in range(3)
    )
    rewards = np.array([row[3] for row in rows])
    batched = task.reward(states, actions, next_states).numpy()
    # Stated tolerance: float32 rounding of the velocity and the control cost only.
    np.testing.assert_allclose(batched, rewards, atol=1e-4)
    assert np.abs(rewards).max() > 0.5  # the comparison is not between near-zero numbers
