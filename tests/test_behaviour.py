"""The per-episode behaviour hook: ``episode_behaviour`` and the two shipped tasks' measures."""

import math

import numpy as np
import pytest
import torch

from mbtrpo.tasks import Task, make_task
from mbtrpo.tasks.base import episode_behaviour
from mbtrpo.tasks.pothole import pothole_task
from mbtrpo.tasks.pothole_env import PotholeEnv, PotholeLayout

POTHOLE_KEYS = {"pothole_steps", "wall_contacts", "large_pothole_side"}
CHEETAH_KEYS = {"forward_speed", "pitch", "flipped_fraction"}


def _episode(rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[torch.Tensor, ...]:
    """(states[T, S], actions[T, A], next_states[T, S]) as float32 tensors."""
    return tuple(
        torch.tensor(np.array([row[i] for row in rows]), dtype=torch.float32) for i in range(3)
    )


def _walk(
    layout: PotholeLayout, actions: list[tuple[float, float]]
) -> tuple[tuple[torch.Tensor, ...], dict[str, int]]:
    """Run ``actions`` in the real Pothole env: the episode's transitions and the counts of its
    ``info`` flags (the env's own account of pothole and wall steps)."""
    env = PotholeEnv(layout)
    state, _ = env.reset(seed=0)
    rows, counts = [], {"pothole": 0, "wall_contact": 0}
    for action in actions:
        step = np.asarray(action, dtype=np.float32)
        next_state, _, terminated, truncated, info = env.step(step)
        rows.append((state, step, next_state))
        counts = {key: counts[key] + int(info[key]) for key in counts}
        state = next_state
        if terminated or truncated:
            break
    return _episode(rows), counts


def _towards(
    start: tuple[float, float], *waypoints: tuple[float, float]
) -> list[tuple[float, float]]:
    """Actions (each entry in [-1, 1]) that walk from ``start`` through ``waypoints`` in order."""
    actions, here = [], np.asarray(start, dtype=np.float64)
    for point in waypoints:
        delta = np.asarray(point, dtype=np.float64) - here
        steps = math.ceil(float(np.abs(delta).max()))
        actions += [tuple(delta / steps)] * steps
        here = np.asarray(point, dtype=np.float64)
    return actions


# --- Pothole (default layout: start (5, 5), goal (45, 45), largest pothole (25, 25) r 7) ------


def test_straight_path_goes_through_the_large_pothole() -> None:
    task = make_task("pothole")
    layout = PotholeLayout()
    (states, actions, next_states), counts = _walk(layout, [(1.0, 1.0)] * 26)  # to (31, 31)
    measures = episode_behaviour(task, states, actions, next_states)
    assert measures is not None and set(measures) == POTHOLE_KEYS
    # Inside while |x − 25|·√2 < 7: x = 21 … 29, nine steps; no other pothole before (31, 31).
    assert measures["pothole_steps"] == 9.0 == counts["pothole"]
    assert measures["wall_contacts"] == 0.0 == counts["wall_contact"]
    # The first position as far along the diagonal as the centre is the centre itself.
    assert measures["large_pothole_side"] == 0.0
    assert all(type(value) is float for value in measures.values())


def test_detour_above_passes_on_the_left() -> None:
    layout = PotholeLayout()
    # Up the left side, then along the top: 7 from the potholes at (12, 20) and (28, 38).
    (states, actions, next_states), counts = _walk(layout, _towards((5, 5), (5, 45), (45, 45)))
    measures = make_task("pothole").behaviour(states, actions, next_states)  # type: ignore[misc]
    assert counts == {"pothole": 0, "wall_contact": 0}
    assert measures == {"pothole_steps": 0.0, "wall_contacts": 0.0, "large_pothole_side": 1.0}


def test_detour_below_along_the_wall_passes_on_the_right() -> None:
    layout = PotholeLayout()
    # Down to the wall, 40 steps pushing into it (-1 in y) along the bottom, then up the right.
    actions = [(0.0, -1.0)] * 5 + [(1.0, -1.0)] * 40 + [(0.0, 1.0)] * 45
    (states, actions_t, next_states), counts = _walk(layout, actions)
    measures = episode_behaviour(make_task("pothole"), states, actions_t, next_states)
    assert counts == {"pothole": 0, "wall_contact": 40}  # (5, 1) -> (5, 0) touches no wall
    assert measures == {"pothole_steps": 0.0, "wall_contacts": 40.0, "large_pothole_side": -1.0}


def test_path_that_stops_before_the_large_pothole_has_no_side() -> None:
    (states, actions, next_states), _ = _walk(PotholeLayout(), [(1.0, 1.0)] * 10)  # to (15, 15)
    measures = episode_behaviour(make_task("pothole"), states, actions, next_states)
    assert measures is not None
    assert measures["pothole_steps"] == 0.0 and measures["wall_contacts"] == 0.0
    assert math.isnan(measures["large_pothole_side"])


def test_side_is_taken_from_the_pothole_centre_not_the_start_goal_line() -> None:
    # The largest pothole (r 5) well above the diagonal: the straight path passes it on its
    # right although it never leaves the start–goal line.
    layout = PotholeLayout(potholes=((15.0, 35.0, 5.0), (40.0, 10.0, 2.0)))
    (states, actions, next_states), _ = _walk(layout, [(1.0, 1.0)] * 40)
    measures = episode_behaviour(pothole_task(layout), states, actions, next_states)
    assert measures == {"pothole_steps": 0.0, "wall_contacts": 0.0, "large_pothole_side": -1.0}


def test_pothole_measures_agree_with_the_env_on_a_random_walk() -> None:
    layout = PotholeLayout()
    rng = np.random.default_rng(3)
    drift = [tuple(a) for a in rng.uniform(-0.6, 1.0, size=(400, 2))]
    (states, actions, next_states), counts = _walk(layout, drift)
    measures = episode_behaviour(make_task("pothole"), states, actions, next_states)
    assert measures is not None
    assert measures["pothole_steps"] == counts["pothole"]
    assert measures["wall_contacts"] == counts["wall_contact"]


# --- HalfCheetah ---------------------------------------------------------------------------


def test_halfcheetah_measures_on_synthetic_states() -> None:
    task = make_task("halfcheetah")
    next_states = torch.zeros(4, 18)
    next_states[:, 17] = torch.tensor([1.0, 2.0, 3.0, 4.0])  # x velocity, m/s
    next_states[:, 1] = torch.tensor([0.0, 0.2, 2.0, -2.0])  # rooty, rad
    next_states[:, 0] = 5.0  # rootz: must not be read as the pitch
    measures = episode_behaviour(task, torch.zeros(4, 18), torch.zeros(4, 6), next_states)
    assert measures is not None and set(measures) == CHEETAH_KEYS
    assert measures["forward_speed"] == pytest.approx(2.5)
    assert measures["pitch"] == pytest.approx(0.05, abs=1e-7)
    assert measures["flipped_fraction"] == 0.5  # |2.0| and |-2.0| exceed π/2


def test_halfcheetah_flipped_fraction_takes_the_angle_modulo_a_turn() -> None:
    next_states = torch.zeros(3, 18)
    # A full roll that landed upright, one upside down past π, one upside down the other way.
    next_states[:, 1] = torch.tensor([2 * math.pi + 0.1, 3.3, -3.3])
    measures = make_task("halfcheetah").behaviour(  # type: ignore[misc]
        torch.zeros(3, 18), torch.zeros(3, 6), next_states
    )
    assert measures["flipped_fraction"] == pytest.approx(2 / 3)
    assert measures["pitch"] == pytest.approx((2 * math.pi + 0.1) / 3, rel=1e-6)


def test_halfcheetah_indices_agree_with_the_simulator() -> None:
    task = make_task("halfcheetah")
    env = task.make_env()
    simulator = env.unwrapped
    assert [simulator.model.joint(i).name for i in range(3)] == ["rootx", "rootz", "rooty"]
    rng = np.random.default_rng(0)
    state, _ = env.reset(seed=0)
    x_start = float(simulator.data.qpos[0])
    rows = []
    for _ in range(200):
        action = rng.uniform(-1, 1, size=6).astype(np.float32)
        next_state, *_ = env.step(action)
        np.testing.assert_allclose(next_state[:2], simulator.data.qpos[1:3])  # rootz, rooty
        rows.append((state, action, next_state))
        state = next_state
    states, actions, next_states = _episode(rows)
    measures = episode_behaviour(task, states, actions, next_states)
    assert measures is not None
    pitches = np.array([row[2][1] for row in rows])
    assert measures["pitch"] == pytest.approx(pitches.mean(), abs=1e-6)
    # The mean step velocity is the distance run over the time taken.
    distance = float(simulator.data.qpos[0]) - x_start
    assert measures["forward_speed"] == pytest.approx(distance / (200 * simulator.dt), abs=1e-4)

    # Turned upside down (rooty = π, lifted off the ground), it lands on its back and stays.
    qpos = simulator.data.qpos.copy()
    qpos[1], qpos[2] = 1.0, math.pi
    simulator.set_state(qpos, np.zeros_like(simulator.data.qvel))
    state = np.concatenate([qpos[1:], np.zeros(10)])  # the observation, velocity 0
    rows = []
    for _ in range(50):
        action = np.zeros(6, dtype=np.float32)
        next_state, *_ = env.step(action)
        rows.append((state, action, next_state))
        state = next_state
    env.close()
    flipped = episode_behaviour(task, *_episode(rows))
    assert flipped is not None and flipped["flipped_fraction"] == 1.0
    assert abs(flipped["pitch"]) > math.pi / 2
    assert measures["flipped_fraction"] == 0.0  # random actions did not turn it over


# --- episode_behaviour's cases ---------------------------------------------------------------


def _task(behaviour: object) -> Task:
    pothole = make_task("pothole")
    return Task(name="hooked", env_id=pothole.env_id, reward=pothole.reward, behaviour=behaviour)  # type: ignore[arg-type]


def test_no_hook_or_no_transition_gives_none() -> None:
    pothole = make_task("pothole")
    plain = Task(name="plain", env_id=pothole.env_id, reward=pothole.reward)
    assert plain.behaviour is None
    one = (torch.zeros(1, 2), torch.zeros(1, 2), torch.ones(1, 2))
    assert episode_behaviour(plain, *one) is None
    empty = (torch.zeros(0, 2), torch.zeros(0, 2), torch.zeros(0, 2))
    assert episode_behaviour(pothole, *empty) is None
    assert (
        episode_behaviour(make_task("halfcheetah"), *(torch.zeros(0, n) for n in (18, 6, 18)))
        is None
    )


def test_values_are_converted_to_floats() -> None:
    task = _task(
        lambda s, a, n: {
            "steps": len(s),
            "mean": n.mean(),
            "numpy": np.float32(0.5),
            "nan": math.nan,
        }
    )
    measures = episode_behaviour(task, torch.zeros(3, 2), torch.zeros(3, 2), torch.ones(3, 2))
    assert measures is not None
    assert {key: type(value) for key, value in measures.items()} == dict.fromkeys(measures, float)
    assert measures["steps"] == 3.0 and measures["mean"] == 1.0 and measures["numpy"] == 0.5
    assert math.isnan(measures["nan"])


@pytest.mark.parametrize(
    ("returned", "named"),
    [
        ([1.0, 2.0], "returned a list"),
        (None, "returned a NoneType"),
        ({"speed": "fast"}, "measure 'speed' is a str"),
        ({"speed": torch.ones(2)}, "measure 'speed' is a Tensor"),
        ({3: 1.0}, "name 3 of type int"),
    ],
)
def test_a_bad_hook_is_refused_in_one_line(returned: object, named: str) -> None:
    task = _task(lambda s, a, n: returned)
    with pytest.raises(ValueError) as error:
        episode_behaviour(task, torch.zeros(2, 2), torch.zeros(2, 2), torch.zeros(2, 2))
    message = str(error.value)
    assert message.startswith("task 'hooked': ") and named in message and "\n" not in message


def test_lengths_that_differ_are_refused() -> None:
    with pytest.raises(ValueError, match="differ in length"):
        episode_behaviour(
            make_task("pothole"), torch.zeros(3, 2), torch.zeros(2, 2), torch.zeros(3, 2)
        )


@pytest.mark.parametrize(
    ("name", "state_dim", "action_dim"), [("pothole", 2, 2), ("halfcheetah", 18, 6)]
)
def test_the_declared_measure_names_are_what_the_hook_returns(
    name: str, state_dim: int, action_dim: int
) -> None:
    task = make_task(name)
    generator = torch.Generator().manual_seed(0)
    states = torch.rand(5, state_dim, generator=generator) * 10
    actions = torch.rand(5, action_dim, generator=generator)
    measures = episode_behaviour(task, states, actions, states + 0.1)
    assert measures is not None and tuple(measures) == task.behaviour_names
