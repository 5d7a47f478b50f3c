"""Task options from a config file: Pothole's layouts, pothole contact and reward readings."""

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from mbtrpo.cli import main
from mbtrpo.config.building import build_config
from mbtrpo.config.sections import ConfigError
from mbtrpo.tasks import LAYOUTS, PotholeLayout, halfcheetah_task, make_task, register_task
from mbtrpo.tasks.pothole import PotholeRules
from tests.conftest import TINY_CLI_FLAGS
from tests.test_pothole import _random_transitions

# A run id of the default configuration before task options existed (tests/test_validation's
# pinned id is the stronger check; this one covers the options' own normalisation).
DEFAULT_ID = build_config({}).run_id()


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"layout": "default"},
        {"reward": "progress", "pothole_ends_episode": False},
        {"layout": {"goal": [45, 45], "goal_radius": 2.0}},  # the default layout written out
    ],
)
def test_options_at_their_defaults_leave_the_run_id_alone(options: dict) -> None:
    config = build_config({"task_options": options})
    assert config.task_options == {}
    assert config.run_id() == DEFAULT_ID


def test_options_away_from_their_defaults_enter_the_run_id() -> None:
    ids = {
        build_config({"task_options": options}).run_id()
        for options in (
            {},
            {"layout": "offset"},
            {"layout": "wall"},
            {"reward": "timed"},
            {"pothole_ends_episode": True},
            {"layout": {"goal": [40, 45]}},
        )
    }
    assert len(ids) == 6
    # A preset written out as a mapping is the preset.
    offset = LAYOUTS["offset"]
    written = {"potholes": [list(hole) for hole in offset.potholes]}
    assert build_config({"task_options": {"layout": written}}).task_options == {"layout": "offset"}


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"layout": "maze"}, "layout: unknown preset 'maze'; presets: default, offset, wall"),
        ({"layout": {"start": [25, 25]}}, "the start [25.0, 25.0] lies inside a pothole"),
        ({"layout": {"goal": [60, 45]}}, "goal (60.0, 45.0) is outside the world"),
        ({"layout": {"goal": [25, 25]}}, "the goal [25.0, 25.0] lies inside a pothole"),
        ({"layout": {"potholes": [[1, 2]]}}, "layout: potholes.0.2: Field required"),
        ({"layout": {"potholes": [[1, 2, -1]]}}, "the radius must be in (0, 50]"),
        ({"layout": {"max_episode_steps": 0}}, "layout: max_episode_steps"),
        ({"layout": {"walls": []}}, "layout: walls: unknown key"),
        ({"layout": 3}, "layout: a preset name or a mapping"),
        ({"reward": "sparse"}, "reward: Input should be 'progress' or 'timed'"),
        ({"pothole_ends_episode": 1}, "pothole_ends_episode: Input should be a valid boolean"),
        ({"teleport": True}, "task_options: teleport: unknown key"),
    ],
)
def test_bad_options_are_one_line(options: dict, message: str) -> None:
    with pytest.raises(ConfigError) as error:
        build_config({"task_options": options})
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_task_without_options_refuses_them(monkeypatch: pytest.MonkeyPatch) -> None:
    from mbtrpo.tasks import base

    monkeypatch.setattr(base, "_REGISTRY", dict(base._REGISTRY))  # this test's alone
    register_task("optionless", halfcheetah_task)  # validation never builds it
    with pytest.raises(ConfigError, match="task 'optionless' takes no task_options"):
        build_config({"task": "optionless", "task_options": {"layout": "offset"}})
    with pytest.raises(ConfigError, match="task_options: layout: unknown key"):
        build_config({"task": "halfcheetah", "task_options": {"layout": "offset"}})


def test_the_flip_penalty_is_the_planners_alone_and_leaves_the_run_id_at_zero() -> None:
    # HalfCheetah's flip_penalty: the planners' reward less the penalty for each next state
    # on its back (pitch modulo 2π beyond π/2); the environment is HalfCheetah-v5's own.
    plain = build_config({"task": "halfcheetah"})
    zero = build_config({"task": "halfcheetah", "task_options": {"flip_penalty": 0}})
    ten = build_config({"task": "halfcheetah", "task_options": {"flip_penalty": 10}})
    assert plain.run_id() == zero.run_id() != ten.run_id()
    state, action = torch.zeros(4, 18), torch.full((4, 6), 0.5)
    after = torch.zeros(4, 18)
    after[:, 17] = 2.0  # m/s forward
    after[:, 1] = torch.tensor([0.3, math.pi, -1.6, 2 * math.pi + 0.1])  # rad: the last rolled
    reward = make_task("halfcheetah").reward(state, action, after)
    penalised = make_task("halfcheetah", {"flip_penalty": 10}).reward(state, action, after)
    assert torch.allclose(reward, torch.full((4,), 2.0 - 0.1 * 6 * 0.25))
    assert torch.allclose(reward - penalised, torch.tensor([0.0, 10.0, 10.0, 0.0]))
    assert make_task("halfcheetah", {"flip_penalty": 10}).env_id == make_task("halfcheetah").env_id
    with pytest.raises(ConfigError, match="flip_penalty"):
        build_config({"task": "halfcheetah", "task_options": {"flip_penalty": -1}})


def test_presets_are_not_mirror_symmetric_about_the_start_goal_line() -> None:
    for name in ("offset", "wall"):
        holes = {(x, y, r) for x, y, r in LAYOUTS[name].potholes}
        mirrored = {(y, x, r) for x, y, r in holes}
        assert holes != mirrored, name
    # The default is (that is why the others exist).
    holes = set(LAYOUTS["default"].potholes)
    assert holes == {(y, x, r) for x, y, r in holes} - {(38.0, 36.0, 4.0)} | {(36.0, 38.0, 4.0)}


def test_timed_reward_agrees_with_the_environment_and_costs_each_step() -> None:
    task = make_task("pothole", {"reward": "timed"})
    env = task.make_env().unwrapped
    transitions = _random_transitions(env, 2000, seed=3)
    states, actions, next_states = (
        torch.tensor(np.array([t[i] for t in transitions])) for i in range(3)
    )
    expected = np.array([t[3] for t in transitions])
    np.testing.assert_allclose(
        task.reward(states, actions, next_states).numpy(), expected, atol=1e-4
    )
    progress = PotholeRules(PotholeLayout()).reward(states, actions, next_states)
    np.testing.assert_allclose(
        (progress - task.reward(states, actions, next_states)).numpy(), 0.5, atol=1e-5
    )


def test_pothole_ends_episode_from_the_options() -> None:
    task = make_task("pothole", {"pothole_ends_episode": True, "layout": "wall"})
    env = task.make_env()
    env.reset(seed=0)
    # Walk up the left edge into the wall of potholes at (5, 45): the episode ends there.
    for _ in range(60):
        _, _, terminated, _, info = env.step(np.array([0.0, 1.0], np.float32))
        if terminated:
            break
    assert terminated and info["pothole"] and not info["reached_goal"]


def test_a_layout_mapping_in_a_config_file_runs_through_the_cli(tmp_path: Path) -> None:
    config_file = tmp_path / "layout.yaml"
    config_file.write_text(
        "task: pothole\n"
        "task_options:\n"
        "  layout:\n"
        "    start: [5, 45]\n"
        "    goal: [45, 5]\n"
        "    potholes: [[25, 25, 6], [15, 30, 3]]\n"
        "    max_episode_steps: 20\n"
        "  reward: timed\n"
    )
    out = tmp_path / "r"
    args = ["run", "--config", str(config_file), "--method", "rs-planner", "--epochs", "1"]
    assert main([*args, "--out", str(out), "--quiet", *TINY_CLI_FLAGS]) == 0
    run = pd.read_parquet(out / "runs").iloc[0]
    assert '"start":[5.0,45.0]' in run["config"] and '"reward":"timed"' in run["config"]
    episodes = pd.read_parquet(out / "episodes")
    # The layout's own time limit reached the environment: 48 planner steps, episodes of 20.
    assert len(episodes) == 2 and (episodes["length"] == 20).all()


def test_a_bad_layout_in_a_config_file_exits_2_before_work(tmp_path: Path, capsys) -> None:
    config_file = tmp_path / "layout.yaml"
    config_file.write_text("task_options:\n  layout:\n    start: [25, 25]\n")
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--config", str(config_file), "--out", str(tmp_path / "r")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "lies inside a pothole" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_a_registered_options_model_reaches_the_factory(monkeypatch: pytest.MonkeyPatch) -> None:
    from mbtrpo.config.strict_yaml import Float, StrictModel
    from mbtrpo.tasks import Task, base, register_task

    monkeypatch.setattr(base, "_REGISTRY", dict(base._REGISTRY))  # registered for this test only

    class Options(StrictModel):
        scale: Float = 1.0

    pothole = make_task("pothole")
    seen: list[float] = []

    def factory(options: Options) -> Task:
        seen.append(options.scale)
        return Task(name="scaled", env_id=pothole.env_id, reward=pothole.reward)

    register_task("scaled", factory, options=Options)
    assert build_config({"task": "scaled"}).run_id() != DEFAULT_ID
    config = build_config({"task": "scaled", "task_options": {"scale": 2.0}})
    assert config.task_options == {"scale": 2.0}
    make_task("scaled", config.task_options)
    assert seen == [2.0]
    with pytest.raises(ConfigError, match="task_options: scale: Input should be a valid number"):
        build_config({"task": "scaled", "task_options": {"scale": "big"}})
    assert build_config({"task": "scaled", "task_options": {"scale": 1.0}}).task_options == {}
