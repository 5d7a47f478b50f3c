"""The report's "What the clone inherited": a small real store made by the command line (tiny
runs of MB-TRPO, MB-MF with and without DAgger or denoised labels, and TRPO), and old stores
that predate the measurement."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mbtrpo.cli import main
from mbtrpo.config.building import build_config
from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.report.inheritance import (
    CSV_NAME,
    NO_TRANSFER,
    SECTION,
    behaviour_table,
    inheritance,
)
from mbtrpo.report.inheritance_tables import inheritance_blocks
from mbtrpo.report.load import load
from mbtrpo.report.summary import summary_table
from mbtrpo.report.variants import Variant
from mbtrpo.results.store import ResultStore
from tests.conftest import TINY_CLI_FLAGS

DATA = Path(__file__).resolve().parents[1] / "data"
# A short layout whose small pothole lies off the start–goal line: the tiny teacher finishes
# several 100-step episodes and reaches the goal, so that its returns (and retentions) exist.
LAYOUT = """\
task_options:
  layout:
    goal: [25, 25]
    goal_radius: 3
    potholes: [[12, 19, 2.5]]
    max_episode_steps: 100
"""
RUNS = {  # variant label -> (method, seeds, extra --set)
    "mbtrpo (custom layout)": ("mbtrpo", (0, 1), ()),
    "trpo (custom layout)": ("trpo", (0,), ()),
    "mbmf (custom layout)": ("mbmf", (0,), ()),
    "mbmf (custom layout, DAgger 1×1)": (
        "mbmf",
        (0,),
        ("transfer.dagger_iterations=1", "transfer.dagger_rollouts=1"),
    ),
    "mbmf (custom layout, labels top-k)": ("mbmf", (0,), ("transfer.labels=top-k",)),
}
TRANSFERS = [label for label, (method, _, _) in RUNS.items() if method != "trpo"]


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("inheritance")
    layout = root / "layout.yaml"
    layout.write_text(LAYOUT)
    out = root / "r"
    for method, seeds, sets in RUNS.values():
        for seed in seeds:
            argv = ["run", "--task", "pothole", "--method", method, "--seed", str(seed)]
            argv += ["--epochs", "2", "--out", str(out), "--quiet", *TINY_CLI_FLAGS]
            argv += ["--config", str(layout), "--set", "teacher.steps_per_epoch=150"]
            argv += [arg for text in sets for arg in ("--set", text)]
            assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def report(store: Path) -> Path:
    out = store.parent / "report"
    assert main(["report", str(store), "--out", str(out)]) == 0
    return out


def _section(report: Path) -> str:
    text = (report / "report.md").read_text()
    return text.split(f"## {SECTION}\n")[1].split("\n## ")[0]


def _runs(store: Path) -> pd.DataFrame:
    """The store's runs with their variant labels."""
    runs = pd.read_parquet(store / "runs")
    configs = [ExperimentConfig.from_stored(str(text)) for text in runs["config"]]
    return runs.assign(label=[Variant.of(config).label for config in configs])


def _numbers(report: Path) -> pd.DataFrame:
    return pd.read_csv(report / CSV_NAME, keep_default_na=False, na_values=[""])


def _number(numbers: pd.DataFrame, variant: str, policy: str, quantity: str) -> pd.Series:
    found = numbers[
        (numbers["variant"] == variant)
        & (numbers["policy"] == policy)
        & (numbers["quantity"] == quantity)
    ]
    assert len(found) == 1, (variant, policy, quantity)
    return found.iloc[0]


def test_the_section_names_every_variant_apart_with_its_seeds(report: Path) -> None:
    section = _section(report)
    assert f"### {SECTION} on pothole" in section
    for label in TRANSFERS:
        seeds = ", ".join(str(seed) for seed in RUNS[label][1])
        assert f"\n| {label} | {seeds} | " in section  # the fit table: one row per variant
        assert f"\n| {label} | clone | {seeds} | " in section
        assert f"\n| {label} | teacher | {seeds} | " in section
    assert "\n| trpo (custom layout) | TRPO untrained | 0 | " in section
    assert "| large_pothole_side: left |" in section and "| wall_contacts |" in section
    assert "predates" not in section
    assert f"<h2>{SECTION}</h2>" in (report / "report.html").read_text()
    # The other parts of the report, and the summary, name the variants apart too.
    everything = (report / "report.md").read_text().split(f"## {SECTION}\n")[1]
    comparison = everything.split("## Every variant against a baseline")[1]
    for label in TRANSFERS:
        assert f"\n| {label} | " in comparison


def test_the_summary_names_dagger_and_labels_apart(store: Path) -> None:
    variants = set(summary_table(ResultStore.open(store, create=False))["variant"])
    assert set(RUNS) <= variants


def test_retention_and_explained_variance_are_the_stored_ones(store: Path, report: Path) -> None:
    runs, numbers = _runs(store), _numbers(report)
    curves = pd.read_parquet(store / "curves")
    clone = curves[curves["stage"] == "clone"].set_index("run_id")
    finite = 0
    for label in TRANSFERS:
        ids = runs.loc[runs["label"] == label, "run_id"]
        assert len(ids) == len(RUNS[label][1])
        for column, quantity in (
            ("retention", "retention"),
            ("stochastic_retention", "stochastic retention"),
            ("explained_variance", "explained variance"),
            ("eval_return_mean", "return"),
            ("eval_stochastic_return_mean", "return, drawn actions"),
        ):
            policy = "clone"
            stored = clone.loc[ids, column].to_numpy(float)
            defined = stored[np.isfinite(stored)]
            number = _number(numbers, label, policy, quantity)
            assert number["n"] == len(defined)
            if len(defined):
                assert number["mean"] == pytest.approx(defined.mean())
            finite += column == "retention" and len(defined) > 0
        teacher = _number(numbers, label, "teacher", "return")
        assert teacher["mean"] == pytest.approx(clone.loc[ids, "teacher_return_mean"].mean())
        per_dim = [json.loads(text) for text in clone.loc[ids, "explained_variance_per_dim"]]
        for dim, values in enumerate(zip(*per_dim, strict=True)):
            quantity = f"explained variance, dimension {dim}"
            mean = _number(numbers, label, "clone", quantity)["mean"]
            assert mean == pytest.approx(np.mean(values))
    assert finite > 0  # some teacher's return was positive: a retention was compared
    # A variant with a seed whose teacher returned <= 0 says how many seeds have a retention.
    section = _section(report)
    for label in TRANSFERS:
        number = _number(numbers, label, "clone", "retention")
        seeds = len(RUNS[label][1])
        if 0 < number["n"] < seeds:
            assert f"({number['n']} of {seeds} seeds)" in section


def test_dagger_untrained_trpo_and_behaviour_come_from_their_rows(
    store: Path, report: Path
) -> None:
    runs, numbers = _runs(store), _numbers(report)
    curves = pd.read_parquet(store / "curves")
    episodes = pd.read_parquet(store / "episodes")
    dagger_label = "mbmf (custom layout, DAgger 1×1)"
    (dagger_run,) = runs.loc[runs["label"] == dagger_label, "run_id"]
    dagger = curves[(curves["run_id"] == dagger_run) & (curves["stage"] == "dagger")]
    assert dagger["step"].tolist() == [1]
    rollout = _number(numbers, dagger_label, "clone", "DAgger iteration 1: rollout return")
    assert rollout["mean"] == pytest.approx(dagger["reward"].iloc[0])
    assert "\n| mbmf (custom layout, DAgger 1×1) | 0 | " in _section(report)
    without = numbers.loc[numbers["variant"] == "mbmf (custom layout)", "quantity"]
    assert not any(quantity.startswith("DAgger") for quantity in without)

    (trpo_run,) = runs.loc[runs["method"] == "trpo", "run_id"]
    first = curves[(curves["run_id"] == trpo_run) & (curves["stage"] == "learner")]
    first = first[first["step"] == 0]
    untrained = _number(numbers, "trpo (custom layout)", "TRPO untrained", "return")
    assert untrained["mean"] == pytest.approx(first["eval_return_mean"].iloc[0])
    evaluation = episodes[
        (episodes["run_id"] == trpo_run)
        & (episodes["stage"] == "evaluation")
        & (episodes["evaluation"] == 0)
        & (episodes["protocol"] == "deterministic")
    ]
    walls = [json.loads(text)["wall_contacts"] for text in evaluation["behaviour"]]
    got = _number(numbers, "trpo (custom layout)", "TRPO untrained", "behaviour: wall_contacts")
    assert got["mean"] == pytest.approx(np.mean(walls))

    label = "mbmf (custom layout)"
    (run,) = runs.loc[runs["label"] == label, "run_id"]
    mine = episodes[episodes["run_id"] == run]
    played = mine[(mine["stage"] == "clone") & (mine["protocol"] == "deterministic")]
    started = set(played["teacher_episode"].astype(int))
    teacher = mine[(mine["stage"] == "teacher") & mine["episode"].isin(started)]
    assert len(teacher) == len(started) > 0
    for policy, rows in (("clone", played), ("teacher", teacher)):
        behaviour = [json.loads(text) for text in rows["behaviour"]]
        mean = _number(numbers, label, policy, "behaviour: pothole_steps")["mean"]
        assert mean == pytest.approx(np.mean([b["pothole_steps"] for b in behaviour]))
        sides = [b["large_pothole_side"] for b in behaviour]
        shares = {
            word: _number(numbers, label, policy, f"behaviour: large_pothole_side: {word}")["mean"]
            for word in ("left", "right", "through", "not reached")
        }
        assert sum(shares.values()) == pytest.approx(1.0)
        assert shares["left"] == pytest.approx(np.mean([s == 1 for s in sides]))
        assert shares["not reached"] == pytest.approx(np.mean([s is None for s in sides]))


def test_runs_that_predate_the_measurement_are_left_out_with_a_note(store: Path) -> None:
    data = load(store)
    runs = _runs(store)
    (old,) = runs.loc[runs["label"] == "mbmf (custom layout)", "run_id"]
    older = data.curves[~((data.curves["run_id"] == old) & (data.curves["stage"] == "clone"))]
    result = inheritance(dataclasses.replace(data, curves=older, per_run=None))
    assert "mbmf (custom layout)" not in {group.name for group in result.groups}
    assert result.notes[0].startswith("1 transfer run predates the measurement")
    assert "mbmf (custom layout) (1)" in result.notes[0]


def test_settings_of_one_variant_are_rows_named_apart(store: Path) -> None:
    data = load(store)
    runs = data.runs.copy()
    other = (runs["method"] == "mbtrpo") & (runs["seed"] == 1)
    config = json.loads(runs.loc[other, "config"].iloc[0])
    config["transfer"]["samples"] = 5000
    runs.loc[other, "config"] = json.dumps(config)
    runs.loc[other, "setting"] = "another"
    result = inheritance(dataclasses.replace(data, runs=runs, per_run=None))
    seeds = {group.name: group.selection.seeds for group in result.groups}
    assert seeds["mbtrpo (custom layout) [transfer.samples=null]"] == [0]
    assert seeds["mbtrpo (custom layout) [transfer.samples=5000]"] == [1]
    assert "mbtrpo (custom layout)" not in seeds


def test_an_old_shipped_store_reports_that_it_predates_the_measurement(tmp_path: Path) -> None:
    out = tmp_path / "report"
    assert main(["report", str(DATA / "fig8-10"), "--out", str(out)]) == 0
    section = _section(out)
    assert "**Not measured: the store predates the measurement.**" in section
    assert "Its 30 transfer runs" in section
    assert not (out / CSV_NAME).exists()
    # Their configurations lack the DAgger and label keys: read as behaviour cloning alone.
    assert "\n| mbmf (critic pre-training) | 10 | " in (out / "report.md").read_text()


def test_a_store_without_transfers_says_nothing_was_cloned() -> None:
    blocks = inheritance_blocks(inheritance(load(DATA / "table1")))
    assert [getattr(block, "text", None) for block in blocks] == [SECTION, NO_TRANSFER]


def test_variant_labels_name_the_transfer_switches() -> None:
    def label(**overrides: object) -> str:
        return Variant.of(build_config(overrides={"method": "mbmf", **overrides})).label

    assert label() == "mbmf"
    assert label(**{"transfer.dagger_iterations": 3}) == "mbmf (DAgger 3×2)"
    assert (
        label(**{"transfer.dagger_iterations": 1, "transfer.dagger_action_noise": 0.1})
        == "mbmf (DAgger 1×2, DAgger noise 0.1)"
    )
    assert label(**{"transfer.dagger_rollouts": 5}) == "mbmf"  # no DAgger: its rollouts unused
    assert label(**{"transfer.labels": "weighted"}) == "mbmf (labels weighted)"
    assert label(**{"transfer.weight_decay": 0.001}) == "mbmf (weight decay 0.001)"
    assert label(**{"transfer.samples": 10_000}) == "mbmf"  # a setting, not a switch
    trpo = build_config(overrides={"method": "trpo", "transfer.labels": "top-k"})
    assert Variant.of(trpo).label == "trpo"  # no transfer, no transfer marks


def test_malformed_behaviour_reads_as_missing() -> None:
    episodes = pd.DataFrame(
        {
            "behaviour": [
                '{"a": 1, "b": null}',
                "not json",
                "[1, 2]",
                None,
                '{"a": "text", "c": true}',
                "[" * 100_000,
            ]
        }
    )
    frame = behaviour_table(episodes)
    assert frame["a"].tolist()[0] == 1.0
    assert all(math.isnan(v) for v in frame["a"].tolist()[1:])
    assert math.isnan(frame.loc[0, "b"]) and frame.loc[4, "c"] == 1.0
