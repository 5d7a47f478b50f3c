"""The method table: what each method runs and reads, as every layer sees it."""

import dataclasses

import pytest

from mbtrpo.config.building import build_config
from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.method_table import METHODS, PlannerKind, method_named
from mbtrpo.config.sections import ConfigError
from mbtrpo.report.variants import Variant
from mbtrpo.results.records import CurveRow, EpisodeRow, Stage
from mbtrpo.results.schema import CURVES_SCHEMA, EPISODES_SCHEMA


def test_each_method_reads_exactly_its_sections() -> None:
    assert METHODS["rs-planner"].sections == {"teacher", "dynamics", "random_shooting"}
    assert METHODS["eff-planner"].sections == {"teacher", "dynamics", "effective_action"}
    assert METHODS["trpo"].sections == {"learner"}
    assert METHODS["mbmf"].sections == {
        "teacher",
        "dynamics",
        "random_shooting",
        "transfer",
        "learner",
    }
    assert build_config({"method": "mbtrpo"}).unused_sections() == {"random_shooting"}
    assert build_config({"method": "trpo"}).unused_sections() == {
        "teacher",
        "dynamics",
        "random_shooting",
        "effective_action",
        "transfer",
    }


def test_the_table_says_who_teaches_and_who_learns() -> None:
    assert METHODS["mbmf"].planner is PlannerKind.RANDOM_SHOOTING
    assert METHODS["mbtrpo"].planner is PlannerKind.EFFECTIVE_ACTION
    assert METHODS["trpo"].planner is None and METHODS["trpo"].learner
    assert [m.name for m in METHODS.values() if m.transfers] == ["mbmf", "mbtrpo"]
    assert not METHODS["eff-planner"].learner


def test_an_unknown_method_is_one_line_naming_the_choices() -> None:
    with pytest.raises(ConfigError) as error:
        build_config({"method": "magic"})
    message = str(error.value)
    assert message.startswith("method: unknown method 'magic'; choose one of rs-planner")
    assert "\n" not in message
    with pytest.raises(ValueError, match="unknown method"):
        method_named("magic")


def test_records_have_exactly_the_columns_of_their_tables() -> None:
    curve_fields = [f.name for f in dataclasses.fields(CurveRow)]
    episode_fields = [f.name for f in dataclasses.fields(EpisodeRow)]
    assert sorted(curve_fields) == sorted(set(CURVES_SCHEMA.names) - {"run_id"})
    assert sorted(episode_fields) == sorted(set(EPISODES_SCHEMA.names) - {"run_id"})
    row = CurveRow(Stage.BC, step=1, real_samples=10, bc_train_loss=0.5).as_row()
    assert row["stage"] == "bc" and type(row["stage"]) is str and row["reward"] is None


def test_variants_mark_the_compared_switches_away_from_their_defaults() -> None:
    def label(**values: object) -> str:
        return Variant.of(build_config(overrides=values)).label

    assert label(method="eff-planner") == "eff-planner"
    assert label(method="eff-planner", **{"teacher.aggregation": False}) == (
        "eff-planner (no aggregation)"
    )
    assert label(method="mbtrpo", **{"learner.critic_pretraining": True}) == (
        "mbtrpo (critic pre-training)"
    )
    assert label(method="trpo", **{"learner.log_std_init": 0.0}) == "trpo (log std 0)"
    # A switch the method does not have is not part of its variant.
    assert label(method="rs-planner", **{"learner.critic_pretraining": True}) == "rs-planner"
    assert label(method="mbmf", **{"learner.log_std_init": 0.0}) == "mbmf"
    assert Variant.default("trpo") == Variant.of(build_config({"method": "trpo"}))


def test_stored_configurations_read_back_with_defaults_and_unregistered_tasks() -> None:
    stored = build_config({"method": "mbmf", "seed": 3}).canonical_json()
    assert ExperimentConfig.from_stored(stored) == build_config({"method": "mbmf", "seed": 3})
    # A setting added after the run was stored takes its default.
    assert ExperimentConfig.from_stored('{"method": "trpo"}').learner.n_envs == 1
    # A user task registered by a module this process has not imported still reads back ...
    assert ExperimentConfig.from_stored('{"task": "my-robot"}').task == "my-robot"
    # ... but a new configuration must name a registered task.
    with pytest.raises(ConfigError, match="unknown task 'my-robot'"):
        build_config({"task": "my-robot"})
    # A run an earlier version accepted is read back as stored, not judged by newer rules.
    old = '{"method": "trpo", "learner": {"n_steps": 512, "eval_every": 256}}'
    assert ExperimentConfig.from_stored(old).learner.eval_every == 256
    beyond = ExperimentConfig.from_stored('{"random_shooting": {"num_sequences": 1000000}}')
    assert beyond.random_shooting.num_sequences == 1_000_000 and beyond.teacher.epochs == 30
    with pytest.raises(ConfigError, match="stored configuration"):
        ExperimentConfig.from_stored('{"teacher": 5}')
    with pytest.raises(ConfigError, match="stored configuration"):
        ExperimentConfig.from_stored("not json")


def test_the_replanning_reading_is_a_variant_of_effective_action_teachers() -> None:
    fresh = {"effective_action.replanning": "fresh"}
    assert Variant.of(build_config(overrides={"method": "eff-planner", **fresh})).label == (
        "eff-planner (fresh re-planning)"
    )
    assert Variant.of(build_config(overrides={"method": "mbtrpo", **fresh})).label == (
        "mbtrpo (fresh re-planning)"
    )
    assert Variant.of(build_config(overrides={"method": "rs-planner", **fresh})).label == (
        "rs-planner"
    )


def test_a_stored_configuration_newer_rules_refuse_reads_back_without_warnings() -> None:
    import json
    import warnings

    valid = build_config({"method": "trpo"})
    values = json.loads(valid.canonical_json())
    values["learner"]["timesteps"] = -5  # refused by today's bounds: read back unvalidated
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # pydantic's serializer warnings would fail here
        stored = ExperimentConfig.from_stored(json.dumps(values))
        # Its lists read back as the tuples the fields declare; its run id as stored.
        assert stored.learner.net_arch == valid.learner.net_arch
        assert isinstance(stored.learner.net_arch, tuple)
        assert stored.learner.timesteps == -5
        assert json.loads(stored.canonical_json()) == values
        # Values of another type than the field's are kept as stored, run id and all.
        for key, odd_value in (("batch_size", 512.0), ("gamma", "0.99"), ("n_envs", True)):
            changed = json.loads(json.dumps(values))
            changed["learner"][key] = odd_value
            read = ExperimentConfig.from_stored(json.dumps(changed))
            assert getattr(read.learner, key) == odd_value
            assert type(getattr(read.learner, key)) is type(odd_value)
            assert json.loads(read.canonical_json()) == changed
        values["learner"]["net_arch"] = "x"  # not even the field's type: kept as stored
        odd = ExperimentConfig.from_stored(json.dumps(values))
        assert odd.learner.net_arch == "x" and len(odd.run_id()) == 16
