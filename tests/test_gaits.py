"""How the learners end: HalfCheetah's gait rule on measures, and the report's counts on the
shipped store of the paper's transfer budget (seed 0's runs, whose rows never change as more
seeds are shipped beside them)."""

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from mbtrpo.report.gaits import MIXED, gait_blocks, gait_groups, gaits_table, majority_gait
from mbtrpo.report.load import load
from mbtrpo.tasks import make_task, task_gaits
from mbtrpo.tasks.halfcheetah import (
    BACKWARD,
    FLIPPED,
    NOSE_DOWN,
    NOSE_UP,
    PART_FLIPPED,
    STILL,
    UPRIGHT,
    halfcheetah_gait,
)

DATA = Path(__file__).resolve().parents[1] / "data"
TRANSFER = DATA / "cheetah-fig9-transfer"


def measures(speed: float, pitch: float, flipped: float) -> dict[str, float]:
    return {"forward_speed": speed, "pitch": pitch, "flipped_fraction": flipped}


@pytest.mark.parametrize(
    ("speed", "pitch", "flipped", "gait"),
    [
        (4.3, 0.02, 0.0, UPRIGHT),
        (3.4, 0.41, 0.0, UPRIGHT),  # a forward lean, not a nose-down gait
        (2.4, 1.10, 0.0, NOSE_DOWN),  # 63°: the nose-down learner of cheetah-fig9-10 seed 4
        (2.0, -0.9, 0.0, NOSE_UP),
        (2.2, 3.31, 0.99, FLIPPED),  # on its back, running forward
        (0.0, 3.2, 0.97, FLIPPED),  # on its back, still: flipped first
        (1.9, 1.58, 0.369, PART_FLIPPED),  # 37% on its back: not nose-down by its mean pitch
        (2.7, 0.64, 0.038, UPRIGHT),  # a few steps past π/2 while leaning
        (2.1, 1.04, 0.136, PART_FLIPPED),  # 14% on its back lifts a lean past TILT
        (0.01, 0.57, 0.0, STILL),
        (-1.5, 0.0, 0.0, BACKWARD),
        (4.0, 2 * math.pi + 0.1, 0.0, UPRIGHT),  # a full roll that landed upright
        (4.0, -2 * math.pi + 1.0, 0.0, NOSE_DOWN),
    ],
)
def test_halfcheetah_gaits_from_measures(
    speed: float, pitch: float, flipped: float, gait: str
) -> None:
    assert halfcheetah_gait(measures(speed, pitch, flipped)) == gait


def test_a_missing_or_nan_measure_names_no_gait() -> None:
    assert halfcheetah_gait({"forward_speed": 1.0, "pitch": 0.0}) is None
    assert halfcheetah_gait(measures(math.nan, 0.0, 0.0)) is None


def test_only_tasks_with_a_gait_rule_are_counted() -> None:
    assert task_gaits("halfcheetah") is not None
    assert task_gaits("pothole") is None
    assert task_gaits("no-such-task") is None
    assert make_task("halfcheetah").gaits[0] == UPRIGHT


def test_a_run_takes_the_gait_of_more_than_half_its_episodes() -> None:
    from collections import Counter

    assert majority_gait(Counter({FLIPPED: 4, STILL: 1})) == FLIPPED
    assert majority_gait(Counter({FLIPPED: 2, STILL: 2, UPRIGHT: 1})) == MIXED
    assert majority_gait(Counter({FLIPPED: 1, STILL: 1})) == MIXED
    assert majority_gait(Counter({"unknown": 5})) == MIXED


SEED0 = {  # run id -> (variant, gait, episodes per gait) of seed 0 at the paper's budget
    "01dc7ac52ed5580b": ("mbtrpo", FLIPPED, {FLIPPED: 5}),
    "db914b09f21fce32": ("mbtrpo (labels top-k)", UPRIGHT, {UPRIGHT: 5}),
    "9b9a010280f8d2d0": ("mbmf", FLIPPED, {FLIPPED: 4, STILL: 1}),
    "da909294cf5fca66": (
        "mbmf (DAgger 3×2, labels top-k, weight decay 0.001)",
        UPRIGHT,
        {UPRIGHT: 5},
    ),
}


def test_the_shipped_learners_gaits_are_their_last_evaluations() -> None:
    groups = gait_groups(load(TRANSFER))
    runs = {run.run_id: run for group in groups for run in group.runs}
    for run_id, (variant, gait, episodes) in SEED0.items():
        run = runs[run_id]
        assert (run.variant, run.gait, run.episodes) == (variant, gait, episodes)
        assert run.teacher == {FLIPPED: 5}  # every seed-0 teacher runs on its back
    # Read independently: the last evaluation's deterministic episodes of one run.
    episodes = pd.read_parquet(TRANSFER / "episodes")
    own = episodes[
        (episodes["run_id"] == "01dc7ac52ed5580b")
        & (episodes["stage"] == "evaluation")
        & (episodes["protocol"] == "deterministic")
    ]
    last = own[own["evaluation"] == own["evaluation"].max()]
    gaits = [halfcheetah_gait(json.loads(text)) for text in last["behaviour"]]
    assert gaits == [FLIPPED] * 5
    assert runs["01dc7ac52ed5580b"].final_return == pytest.approx(last["episode_return"].mean())


def test_the_table_counts_runs_per_gait_per_variant() -> None:
    groups = gait_groups(load(TRANSFER))
    table = gaits_table(groups).set_index("variant")
    assert table.loc["mbtrpo (labels top-k)", "runs upright"] >= 1
    assert table.loc["mbtrpo", "runs flipped"] >= 1
    assert "flipped" in table.loc["mbtrpo", "teacher's episodes the clone started from"]
    total = sum(len(g.runs) for g in groups)
    assert table[[c for c in table.columns if c.startswith("runs ")]].to_numpy().sum() == total


def test_runs_without_behaviour_are_named_not_counted() -> None:
    # data/cheetah-fig9-10 predates the learner's behaviour measures.
    groups = gait_groups(load(DATA / "cheetah-fig9-10"))
    assert groups and all(not g.runs and g.unmeasured for g in groups)
    text = json.dumps([str(b) for b in gait_blocks(groups)])
    assert "stored before the learner's evaluation episodes carried behaviour" in text


def test_a_store_of_a_task_without_gaits_has_no_section() -> None:
    assert gait_blocks(gait_groups(load(DATA / "fig8-transfer"))) == []


def test_a_gait_rule_that_fails_or_names_nothing_counts_as_unknown() -> None:
    import dataclasses

    from mbtrpo.report.gaits import UNKNOWN, _named

    def broken(measures: object) -> str:
        raise KeyError("pitch")

    episodes = pd.DataFrame({"behaviour": [json.dumps(measures(1.0, 0.0, 0.0))] * 2})
    task = make_task("halfcheetah")
    for rule in (broken, lambda m: 7, lambda m: ""):
        counts = _named(dataclasses.replace(task, gait=rule), episodes)
        assert counts == {UNKNOWN: 2}
    assert _named(task, episodes) == {UPRIGHT: 2}
