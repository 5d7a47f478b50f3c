"""`mbtrpo sweep --dry-run`'s estimate: the most specific finished runs give each figure."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.sweep.estimate import (
    PRETRAIN_SECONDS,
    estimate_seconds,
    planner_steps,
    pretrain_seconds,
    rates_from,
)

PRETRAIN = {"pothole": 3000}


def _config(**values: object) -> ExperimentConfig:
    return ExperimentConfig.model_validate(values)


def _runs(
    *finished: tuple[ExperimentConfig, float], failed: ExperimentConfig | None = None
) -> pd.DataFrame:
    rows = [
        {"config": config.canonical_json(), "status": "ok", "wall_time_s": seconds}
        for config, seconds in finished
    ]
    if failed is not None:
        rows.append({"config": failed.canonical_json(), "status": "failed", "wall_time_s": 1.0})
    return pd.DataFrame(rows, columns=["config", "status", "wall_time_s"])


def test_a_run_with_the_same_settings_but_the_seed_takes_their_mean_time() -> None:
    # Fresh re-planning under the timed reward: its cost is nothing like either switch alone's,
    # and only runs of the same settings see that.
    combined = {"task_options": {"reward": "timed"}, "effective_action": {"replanning": "fresh"}}
    runs = _runs(
        (_config(method="mbtrpo", seed=0, experiment="a", **combined), 3000.0),
        (_config(method="mbtrpo", seed=1, experiment="a", **combined), 5000.0),
        (_config(method="mbtrpo", seed=0), 60.0),
        failed=_config(method="mbtrpo", seed=2, **combined),
    )
    seconds, sources = estimate_seconds(
        _config(method="mbtrpo", seed=7, experiment="b", **combined),
        rates_from(runs, PRETRAIN),
        3000,
    )
    assert seconds == pytest.approx(4000.0)
    assert sources == [
        "mbtrpo on pothole: the mean time of the finished runs with the same settings but the seed"
    ]


def _teacher_seconds(config: ExperimentConfig, per_step: float) -> float:
    """A teacher-only run's time: its pretraining and ``per_step`` per planning step."""
    return pretrain_seconds(config, 3000) + per_step * planner_steps(config)


def test_the_planner_rate_comes_from_runs_with_the_same_teacher_settings() -> None:
    short = _config(method="eff-planner", teacher={"epochs": 2})
    fresh = _config(method="eff-planner", effective_action={"replanning": "fresh"})
    runs = _runs((short, _teacher_seconds(short, 0.5)), (fresh, _teacher_seconds(fresh, 9.0)))
    rates = rates_from(runs, PRETRAIN)

    # Another budget of epochs, the same teacher settings: short's rate, not fresh's.
    longer = _config(method="eff-planner", seed=3, teacher={"epochs": 10})
    seconds, sources = estimate_seconds(longer, rates, 3000)
    assert seconds == pytest.approx(_teacher_seconds(longer, 0.5))
    assert sources == [
        "effective_action on pothole: 500.0 ms/step (1 run with these teacher settings)",
        "pretraining on pothole: 0.024 ms per random sample and epoch (default)",
    ]

    # Settings no finished run has: the runs of the kind under the same re-planning reading
    # (fresh re-planning costs several times the pool's per step), said to be other settings.
    timed = _config(method="eff-planner", task_options={"reward": "timed"})
    seconds, sources = estimate_seconds(timed, rates, 3000)
    assert seconds == pytest.approx(_teacher_seconds(timed, 0.5))
    assert "1 run of other teacher settings, none of these: may be far off" in sources[0]
    timed_fresh = _config(
        method="eff-planner",
        task_options={"reward": "timed"},
        effective_action={"replanning": "fresh"},
    )
    seconds, _ = estimate_seconds(timed_fresh, rates, 3000)
    assert seconds == pytest.approx(_teacher_seconds(timed_fresh, 9.0))

    # Nothing of the kind: the default, said so.
    _, sources = estimate_seconds(_config(method="rs-planner"), rates, 3000)
    assert sources[0] == "random_shooting on pothole: 24.0 ms/step (default)"


def test_random_samples_are_counted_as_pretraining_not_as_planning_steps() -> None:
    # HalfCheetah's 50,000 random samples against 30 or 100 planning epochs: counted at the
    # planner's rate, they had made the 30-epoch teacher twice as long as measured.
    rates = rates_from(_runs(), {"halfcheetah": 50_000})
    fig5 = _config(task="halfcheetah", method="rs-planner", teacher={"epochs": 30})
    fig9 = _config(task="halfcheetah", method="rs-planner", teacher={"epochs": 100})
    pretrain = 50_000 * 60 * PRETRAIN_SECONDS
    assert estimate_seconds(fig5, rates, 50_000)[0] == pytest.approx(pretrain + 15_360 * 0.042)
    assert estimate_seconds(fig9, rates, 50_000)[0] == pytest.approx(pretrain + 51_200 * 0.042)
    # Fewer pretraining passes, less pretraining; none without a teacher.
    quick = _config(task="halfcheetah", method="rs-planner", dynamics={"pretrain_epochs": 6})
    assert pretrain_seconds(quick, 50_000) == pytest.approx(pretrain / 10)
    assert pretrain_seconds(_config(task="halfcheetah", method="trpo"), 50_000) == 0.0

    # A store's teacher run measures the planning rate net of its pretraining.
    measured = rates_from(_runs((fig5, pretrain + 15_360 * 0.05)), {"halfcheetah": 50_000})
    assert estimate_seconds(fig9, measured, 50_000)[0] == pytest.approx(pretrain + 51_200 * 0.05)


def test_a_learner_run_adds_the_trpo_rate_of_its_learner_settings() -> None:
    trpo = _config(method="trpo", learner={"timesteps": 4096, "n_envs": 2})
    rates = rates_from(_runs((trpo, 8.192)), PRETRAIN)
    # The rollout's 2048 steps × 2 environments: 4096 steps at 2 ms each, plus the teacher's.
    mbtrpo = _config(method="mbtrpo", learner={"timesteps": 8192, "n_envs": 2})
    seconds, sources = estimate_seconds(mbtrpo, rates, 3000)
    assert seconds == pytest.approx(8192 * 0.002 + _teacher_seconds(mbtrpo, 0.014))
    assert "TRPO on pothole: 2.00 ms/step (1 run with these learner settings)" in sources
    other = _config(method="trpo", learner={"timesteps": 8192})  # one environment
    assert "1 run of other learner settings" in estimate_seconds(other, rates, 3000)[1][0]


def test_a_default_rate_for_settings_away_from_the_papers_says_so() -> None:
    rates = rates_from(_runs(), PRETRAIN)
    assert estimate_seconds(_config(method="eff-planner"), rates, 3000)[1][0] == (
        "effective_action on pothole: 14.0 ms/step (default)"
    )
    fresh = _config(
        method="mbtrpo", effective_action={"replanning": "fresh"}, learner={"timesteps": 4096}
    )
    assert estimate_seconds(fresh, rates, 3000)[1][0] == (
        "effective_action on pothole: 13.5 ms/step (default of fresh re-planning)"
    )
    longer = _config(method="eff-planner", effective_action={"horizon": 20})
    assert estimate_seconds(longer, rates, 3000)[1][0] == (
        "effective_action on pothole: 14.0 ms/step (default, of the paper's teacher settings, "
        "not these: may be far off)"
    )
    # Fresh re-planning's own default where it is measured; with another switch still rough.
    timed = _config(
        method="eff-planner",
        effective_action={"replanning": "fresh"},
        task_options={"reward": "timed"},
    )
    assert estimate_seconds(timed, rates, 3000)[1][0] == (
        "effective_action on pothole: 13.5 ms/step (default of fresh re-planning, measured at "
        "the paper's other teacher settings, not these: may be far off)"
    )


def test_fresh_re_planning_on_halfcheetah_costs_its_measured_default() -> None:
    # The fresh-set reading re-plans from a new set each time: 5.3 times the pool reading per
    # step on HalfCheetah. Priced like the pool reading it came out at 9 CPU-minutes for Figure
    # 5's 30 epochs, against 38-40 measured (data/cheetah-fig5: 2290-2386 s per run).
    rates = rates_from(_runs(), {"halfcheetah": 50_000})
    pool = _config(task="halfcheetah", method="eff-planner", teacher={"epochs": 30})
    fresh = pool.model_copy(
        update={
            "effective_action": pool.effective_action.model_copy(update={"replanning": "fresh"})
        }
    )
    fresh = ExperimentConfig.model_validate(fresh.model_dump())
    pool_seconds, _ = estimate_seconds(pool, rates, 50_000)
    fresh_seconds, sources = estimate_seconds(fresh, rates, 50_000)
    assert (
        sources[0]
        == "effective_action on halfcheetah: 147.0 ms/step (default of fresh re-planning)"
    )
    pretraining = pretrain_seconds(fresh, 50_000)
    assert fresh_seconds == pytest.approx(pretraining + 30 * 512 * 0.147)
    assert 2200 < fresh_seconds < 2400 and fresh_seconds > 3.5 * pool_seconds
    # A store of pool-reading runs alone does not price fresh re-planning at the pool's rate.
    measured = rates_from(_runs((pool, pool_seconds)), {"halfcheetah": 50_000})
    assert estimate_seconds(fresh, measured, 50_000)[1][0] == sources[0]


def test_a_task_without_measured_defaults_says_its_fallback_is_rough() -> None:
    from mbtrpo.sweep.files import import_task_modules
    from tests.sweep_helpers import REPO

    import_task_modules(["examples/pendulum_task.py"], REPO)  # a user's task: no defaults
    pendulum = _config(task="pendulum", method="eff-planner", teacher={"epochs": 2})
    _, sources = estimate_seconds(pendulum, rates_from(_runs(), {}), 2000)
    assert sources[0] == (
        "effective_action on pendulum: 40.0 ms/step "
        "(fallback default, no rate measured for this task: may be far off)"
    )
    # Its runs of another re-planning reading are better than nothing there.
    fresh = _config(task="pendulum", method="eff-planner", effective_action={"replanning": "fresh"})
    runs = _runs((fresh, 2000 * 60 * PRETRAIN_SECONDS + 0.2 * planner_steps(fresh)))
    _, sources = estimate_seconds(pendulum, rates_from(runs, {"pendulum": 2000}), 2000)
    assert sources[0] == (
        "effective_action on pendulum: 200.0 ms/step (1 run of other teacher settings and "
        "re-planning, none of these: may be far off)"
    )


def test_a_runs_cpu_seconds_are_preferred_to_its_wall_time() -> None:
    rows = pd.DataFrame(
        [
            # A loaded machine: 600 s of wall time for 300 s of CPU.
            {"config": _config(method="mbtrpo", seed=0).canonical_json(), "status": "ok",
             "wall_time_s": 600.0, "cpu_time_s": 300.0},
            # Written before cpu_time_s: its wall time stands in.
            {"config": _config(method="mbtrpo", seed=1).canonical_json(), "status": "ok",
             "wall_time_s": 500.0, "cpu_time_s": float("nan")},
        ]
    )  # fmt: skip
    rates = rates_from(rows, PRETRAIN)
    # Beside a run with CPU seconds, the wall-only one is left out: load stretched it.
    seconds, _ = estimate_seconds(_config(method="mbtrpo", seed=2), rates, 3000)
    assert seconds == pytest.approx(300.0)
    # Alone, its wall time stands in, as it does for a figure no CPU-measured run gives.
    seconds, _ = estimate_seconds(
        _config(method="mbtrpo", seed=2), rates_from(rows[1:], PRETRAIN), 3000
    )
    assert seconds == pytest.approx(500.0)
    trpo = [_config(method="trpo", seed=seed, learner={"timesteps": 4096}) for seed in (0, 1)]
    mixed = pd.DataFrame(
        [
            {"config": trpo[0].canonical_json(), "status": "ok", "wall_time_s": 8.0,
             "cpu_time_s": 4.096},
            {"config": trpo[1].canonical_json(), "status": "ok", "wall_time_s": 40.0,
             "cpu_time_s": float("nan")},
        ]
    )  # fmt: skip
    other = _config(method="trpo", seed=2, learner={"timesteps": 8192})  # priced by the rate
    seconds, sources = estimate_seconds(other, rates_from(mixed, PRETRAIN), 3000)
    assert seconds == pytest.approx(8192 * 0.001) and "1 run with these" in sources[0]


def test_a_finished_run_records_its_cpu_seconds(tmp_path: Path) -> None:
    from mbtrpo.results.store import ResultStore
    from mbtrpo.run.pipeline import run_experiment
    from tests.conftest import tiny_config

    run_experiment(tiny_config(method="rs-planner"), ResultStore.open(tmp_path))
    (row,) = ResultStore(tmp_path).read("runs").to_dict("records")
    # The CPU seconds of the run's process over the run: recorded, and more than none.
    assert row["cpu_time_s"] > 0 and row["wall_time_s"] > 0


def test_a_teacher_run_shorter_than_its_pretraining_figure_measures_no_rate() -> None:
    # A pretraining-only run (0 epochs), and one faster than the fixed pretraining figure (a
    # quicker machine): neither may claim a planner rate of 0 ms per step.
    none = _config(method="rs-planner", teacher={"epochs": 0})
    quick = _config(method="rs-planner", seed=1)
    runs = _runs((none, 3.0), (quick, 0.5 * pretrain_seconds(quick, 3000)))
    longer = _config(method="rs-planner", seed=2, teacher={"epochs": 40})  # no same-settings run
    _, sources = estimate_seconds(longer, rates_from(runs, PRETRAIN), 3000)
    assert sources[0] == "random_shooting on pothole: 24.0 ms/step (default)"


def test_a_transfer_run_adds_its_cloning_passes_and_daggers_labels() -> None:
    from mbtrpo.config.method_table import PlannerKind
    from mbtrpo.sweep.dry_run import transfer_sizes
    from mbtrpo.sweep.estimate import (
        CLONING_SECONDS_FIXED,
        CLONING_SECONDS_PER_BATCH,
        DEFAULT_LABEL_SECONDS,
        TransferSizes,
        cloning_seconds,
    )

    sizes = TransferSizes(samples=100_000, horizon=1000)
    bc = _config(task="halfcheetah", method="mbtrpo", teacher={"epochs": 196})
    seconds, labels = cloning_seconds(bc, sizes)
    per_pair = CLONING_SECONDS_FIXED + CLONING_SECONDS_PER_BATCH / 256
    assert labels == 0 and seconds == pytest.approx(30 * 100_000 * 0.9 * per_pair)
    # The Nagabandi preset: 300 epochs at batch 512, then 3 refits on 100,000 + 2,000 i pairs.
    dagger = _config(
        task="halfcheetah",
        method="mbtrpo",
        teacher={"epochs": 196},
        transfer={"epochs": 300, "batch_size": 512, "dagger_iterations": 3, "dagger_rollouts": 2},
    )
    seconds, labels = cloning_seconds(dagger, sizes)
    per_pair = CLONING_SECONDS_FIXED + CLONING_SECONDS_PER_BATCH / 512
    pair_epochs = 300 * 100_000 + sum(300 * (100_000 + 2 * 1000 * i) for i in (1, 2, 3))
    assert labels == 6000 and seconds == pytest.approx(pair_epochs * 0.9 * per_pair)
    # A teacher shorter than the transfer budget clones what it has.
    short = _config(task="halfcheetah", method="mbmf", teacher={"epochs": 10})
    assert cloning_seconds(short, sizes)[0] == pytest.approx(
        30 * 5120 * 0.9 * (CLONING_SECONDS_FIXED + CLONING_SECONDS_PER_BATCH / 256)
    )
    assert cloning_seconds(_config(method="trpo"), sizes) == (0.0, 0.0)

    # In the estimate of a run on a shared teacher: the labels at the planner's default.
    rates = rates_from(_runs(), PRETRAIN)
    without, _ = estimate_seconds(dagger, rates, 50_000, teacher_shared=True)
    priced, sources = estimate_seconds(
        dagger, rates, 50_000, teacher_shared=True, transfer_sizes=sizes
    )
    label = DEFAULT_LABEL_SECONDS[("halfcheetah", PlannerKind.EFFECTIVE_ACTION)]
    assert priced - without == pytest.approx(cloning_seconds(dagger, sizes)[0] + 6000 * label)
    assert any(s.startswith("DAgger labels on halfcheetah: 25 ms per state") for s in sources)
    # The task's sizes as the dry run reads them: HalfCheetah's defaults and episode limit.
    found = transfer_sizes([dagger, _config(method="mbmf"), _config(method="trpo")])
    assert sorted((s.samples, s.horizon) for s in found.values()) == [
        (10_000, 400),
        (100_000, 1000),
    ]
