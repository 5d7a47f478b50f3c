"""Values that cannot run are refused before anything starts: one line, exit 2, nothing written."""

from pathlib import Path

import pytest

from mbtrpo.cli import main
from mbtrpo.config.building import build_config, parse_assignment
from mbtrpo.config.sections import ConfigError
from tests.conftest import TINY_CLI_FLAGS

UNRUNNABLE = [
    ("dynamics.learning_rate=.inf", "dynamics.learning_rate"),
    ("dynamics.noise_std=.inf", "dynamics.noise_std"),
    ("dynamics.learning_rate=1e300", "dynamics.learning_rate"),
    ("transfer.log_std=.nan", "transfer.log_std"),
    ("transfer.log_std=.inf", "transfer.log_std"),
    ("learner.target_kl=.inf", "learner.target_kl"),
    ("learner.net_arch=[0]", "learner.net_arch"),
    ("learner.net_arch=[-5]", "learner.net_arch"),
    ("dynamics.hidden_sizes=[1000000000000]", "dynamics.hidden_sizes"),
    ("random_shooting.num_sequences=1000000000000", "random_shooting.num_sequences"),
    ("random_shooting.horizon=1000000000", "random_shooting.horizon"),
    ("seed=9223372036854775808", "seed"),
    ("learner.n_envs=100000", "learner.n_envs"),
    ("learner.eval_every=1", "learner.eval_every"),
    ("effective_action.max_replans=1000000", "effective_action.max_replans"),
    ("teacher.epochs=true", "teacher.epochs"),
    ("teacher.epochs=0", "teacher.epochs must be at least 1"),
    ("learner.critic_pretraining=1", "learner.critic_pretraining"),
]


@pytest.mark.parametrize(("assignment", "message"), UNRUNNABLE)
def test_unrunnable_values_exit_2_before_anything_runs(
    assignment: str, message: str, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "r"
    argv = ["run", "--method", "mbtrpo", "--out", str(out), "--quiet", *TINY_CLI_FLAGS]
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--set", assignment])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_the_plan_must_fit_in_memory() -> None:
    with pytest.raises(ConfigError, match="would not fit in memory"):
        build_config(
            {"method": "rs-planner", "random_shooting": {"num_sequences": 100_000, "horizon": 101}}
        )
    # The same constants of a planner the method does not use are not its problem.
    build_config(
        {"method": "eff-planner", "random_shooting": {"num_sequences": 100_000, "horizon": 101}}
    )


def test_a_mapping_override_merges_into_its_section() -> None:
    config = build_config(
        {"teacher": {"steps_per_epoch": 64, "aggregation": False}},
        assignments=[parse_assignment("teacher={epochs: 2}")],
    )
    assert (config.teacher.epochs, config.teacher.steps_per_epoch) == (2, 64)
    assert config.teacher.aggregation is False


def test_a_sweep_grid_mapping_merges_into_the_base(tmp_path: Path) -> None:
    from mbtrpo.sweep.files import load_sweep

    path = tmp_path / "s.yaml"
    path.write_text(
        "name: s\nbase: {teacher: {epochs: 3, steps_per_epoch: 64}}\n"
        "grids:\n  - {tasks: [pothole], methods: [rs-planner], seeds: [0],"
        " set: {teacher: {epochs: 1}}}\n"
    )
    (config,) = load_sweep(path).configs
    assert (config.teacher.epochs, config.teacher.steps_per_epoch) == (1, 64)


YAML_FILES = [
    ("teacher:\n  epochs: 1\n  epochs: 2\n", "duplicate key 'epochs' (line 3)"),
    ("a: &x [1, *x]\n", "recursive alias *x"),
    (
        "a: &a [x,x,x,x,x,x,x,x,x,x]\n"
        + "".join(
            f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 10) + "]\n"
            for i in range(8)
        ),
        "values once aliases expand",
    ),
    ("a: " + "[" * 200 + "]" * 200 + "\n", "nested deeper than 50 levels"),
    # Past Python's limit on int conversion (4,300 digits): a ValueError from inside PyYAML.
    ("teacher: {epochs: " + "9" * 5000 + "}\n", "an integer with too many digits (line 1)"),
    ("teacher: {epochs: !!int abc}\n", "not an integer (line 1)"),
    ('teacher: {epochs: !!int ""}\n', "not an integer (line 1)"),
]


@pytest.mark.parametrize(("text", "message"), YAML_FILES)
def test_dangerous_yaml_is_refused_in_one_line(
    text: str, message: str, tmp_path: Path, capsys
) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--config", str(path), "--out", str(tmp_path / "r")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_a_set_value_with_too_many_digits_is_one_line(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--set", "teacher.epochs=" + "9" * 5000, "--out", str(tmp_path / "r")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "an integer with too many digits" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_plain_aliases_still_read(tmp_path: Path) -> None:
    from mbtrpo.config.strict_yaml import read_yaml_mapping

    path = tmp_path / "c.yaml"
    path.write_text("a: &x [1, 2]\nb: *x\n")
    assert read_yaml_mapping(path, "config file") == {"a": [1, 2], "b": [1, 2]}


def test_a_non_utf8_or_huge_file_is_one_line(tmp_path: Path, capsys) -> None:
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    huge = tmp_path / "h.yaml"
    huge.write_text("a: 1\n" * 300_000)
    for path, message in ((binary, "not UTF-8 text"), (huge, "larger than")):
        with pytest.raises(SystemExit) as exit_info:
            main(["run", "--config", str(path), "--out", str(tmp_path / "r")])
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err
