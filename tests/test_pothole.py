"""The Pothole environment and its batched reward."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import mbtrpo  # noqa: F401  (registers the environment)
from mbtrpo.tasks import PotholeEnv, PotholeLayout, make_task
from mbtrpo.tasks.pothole import PotholeRules


def test_env_passes_the_gymnasium_checker() -> None:
    check_env(gym.make("mbtrpo/Pothole-v0").unwrapped, skip_render_check=False)


def _random_transitions(env: PotholeEnv, steps: int, seed: int) -> list[tuple]:
    """Transitions from random states (so walls and potholes are hit often)."""
    rng = np.random.default_rng(seed)
    transitions = []
    env.reset(seed=seed)
    for _ in range(steps):
        # Teleport to a random position to visit every region, including the walls.
        env._position = rng.uniform(0, 50, size=2).astype(np.float32)
        state = env._position.copy()
        action = rng.uniform(-1.5, 1.5, size=2).astype(np.float32)  # some outside the box
        next_state, reward, _, _, info = env.step(action)
        transitions.append((state, action, next_state, reward, info))
    return transitions


def test_batched_reward_and_predicates_agree_with_the_environment() -> None:
    env = PotholeEnv()
    transitions = _random_transitions(env, 5000, seed=1)
    states = torch.tensor(np.array([t[0] for t in transitions]))
    actions = torch.tensor(np.array([t[1] for t in transitions]))
    next_states = torch.tensor(np.array([t[2] for t in transitions]))
    rules = PotholeRules(env.layout)

    expected = np.array([t[3] for t in transitions])
    batched = rules.reward(states, actions, next_states).numpy()
    np.testing.assert_allclose(batched, expected, atol=1e-4)

    walls = np.array([t[4]["wall_contact"] for t in transitions])
    holes = np.array([t[4]["pothole"] for t in transitions])
    goals = np.array([t[4]["reached_goal"] for t in transitions])
    assert walls.sum() > 50 and holes.sum() > 50  # the test visits both kinds of collision
    np.testing.assert_array_equal(rules.wall_contact(states, actions, next_states).numpy(), walls)
    np.testing.assert_array_equal(rules.pothole(states, actions, next_states).numpy(), holes)
    np.testing.assert_array_equal(
        rules.collision(states, actions, next_states).numpy(), walls | holes
    )
    np.testing.assert_array_equal(rules.goal(states, actions, next_states).numpy(), goals)


def test_progress_toward_the_goal_is_positive_reward() -> None:
    env = PotholeEnv(PotholeLayout(potholes=()))
    env.reset(seed=0)
    _, toward, *_ = env.step(np.array([1.0, 1.0], dtype=np.float32))
    _, away, *_ = env.step(np.array([-1.0, -1.0], dtype=np.float32))
    assert toward == pytest.approx(np.sqrt(2), abs=1e-4)
    assert away == pytest.approx(-np.sqrt(2), abs=1e-4)


def test_wall_and_pothole_cost_100_and_info_reports_them() -> None:
    layout = PotholeLayout(start=(0.5, 10.0), potholes=((0.5, 12.0, 1.5),))
    env = PotholeEnv(layout)
    env.reset(seed=0)
    next_state, reward, _, _, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
    assert info["wall_contact"] and not info["pothole"]
    assert next_state[0] == 0.0  # clipped at the wall
    assert reward < -99
    _, reward, terminated, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert info["pothole"] and not info["wall_contact"]
    assert reward < -98 and not terminated  # the default layout does not end the episode


def test_layout_options_goal_ends_episode_and_pothole_can_end_it() -> None:
    env = PotholeEnv(PotholeLayout(start=(44.0, 44.0), potholes=()))
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.array([1.0, 1.0], dtype=np.float32))
    assert terminated and info["reached_goal"]

    env = PotholeEnv(
        PotholeLayout(start=(10.0, 10.0), potholes=((11.0, 10.0, 0.5),), pothole_ends_episode=True)
    )
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert terminated and info["pothole"] and not info["reached_goal"]


def test_time_limit_truncates() -> None:
    env = PotholeEnv(PotholeLayout(max_episode_steps=3, potholes=()))
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, dtype=np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_bad_layouts_are_rejected() -> None:
    with pytest.raises(ValueError, match="outside"):
        PotholeLayout(goal=(60.0, 1.0))
    with pytest.raises(ValueError, match="inside a pothole"):
        PotholeLayout(start=(25.0, 25.0))


def test_render_draws_the_layout_and_the_path() -> None:
    env = PotholeEnv(render_mode="rgb_array")
    env.reset(seed=0)
    before = env.render()
    for _ in range(20):
        env.step(np.array([1.0, 0.2], dtype=np.float32))
    after = env.render()
    assert before is not None and after is not None
    assert before.shape == (400, 400, 3) and before.dtype == np.uint8
    blue = (before[..., 2] > 150) & (before[..., 0] < 100)
    assert blue.mean() > 0.05  # the potholes are drawn
    assert (before != after).any()  # the path is drawn


def test_task_registry_makes_the_pothole_task() -> None:
    task = make_task("pothole")
    assert task.env_id == "mbtrpo/Pothole-v0" and task.pretrain_samples == 3000
    env = task.make_env()
    assert isinstance(env.action_space, gym.spaces.Box)
    with pytest.raises(KeyError, match="known tasks"):
        make_task("nope")
