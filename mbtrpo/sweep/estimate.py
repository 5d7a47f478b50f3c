"""How long a sweep will take, before it starts: ``mbtrpo sweep FILE --dry-run``.

A run is estimated from the store's finished runs (status ``ok``), most specific first:

1. **the same settings** (every setting but the seed and the experiment's name): the mean
   time of those runs. This is what a resumed or extended sweep (more seeds of a reading) meets,
   and the only level that sees how settings interact, such as fresh re-planning under the timed
   reward, which costs many times what either switch costs alone;
2. otherwise ``random samples × pretraining epochs × s_pretrain + planning steps × s_planner
   + learner steps × s_learner``: the model's pretraining on D_rand (a fixed figure per sample
   and pass, :data:`PRETRAIN_SECONDS`), the teacher's planning steps (fine-tuning included in
   the rate) and TRPO's steps. Each rate is the total time over the total steps of runs of
   that kind alone (teacher-only runs, less their pretraining, for the planner rate; ``trpo``
   runs for the learner rate), taken from the runs whose settings that stage reads are the
   same (task, task options, the model, the planner's constants, the teacher's other
   settings; or the learner's settings) where there are any, else from every run of that kind
   and task, labelled as other settings;
3. otherwise the defaults below, measured on this project's 2-core machine (one thread per run).

A transfer run (MB-MF, MB-TRPO) priced by its parts adds its transfer stage at measured
defaults (``benchmarks/transfer_cost.py``): behaviour cloning's passes over the cloned pairs
(:data:`CLONING_SECONDS_FIXED`, :data:`CLONING_SECONDS_PER_BATCH`) and, with DAgger, each
iteration's rollouts labelled by the teacher's planner (:data:`DEFAULT_LABEL_SECONDS` per
visited state, at most the task's episode horizon per rollout) and its refit on every pair so
far. At the paper's 30 epochs this is seconds; the Nagabandi preset's 300 epochs and 3 x 2
rollouts on HalfCheetah add about five minutes a run. Not priced: the clone's measurement
episodes, DAgger's environment steps and critic pre-training (seconds each), and a
``transfer.behaviour_filter``'s smaller set of pairs (priced as unfiltered).

A run's time is its CPU seconds (``cpu_time_s``, all its threads) where it recorded them, else
its wall time (runs written before the column), which counts the time other work on the machine
took from it; where runs of both kinds measure one figure, the wall times are left out. An
estimate is rough either way and says where each figure came from.

A run that takes its teacher from the store (:mod:`mbtrpo.run.teachers`) is priced by its parts with
the teacher at zero. Its own recorded time counts no teacher: a teacher-only run of that kind
mostly measures no planner rate (its time is below its pretraining figure), but it does enter
the mean of its settings (level 1), which a run of those settings that makes its teacher then
underestimates; in a sweep the same run makes the teacher each time (the file's first that needs
it), so this happens only when another part of the file (``--only``) ran first.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.method_table import PlannerKind

DEFAULT_PLANNER_SECONDS: dict[tuple[str, PlannerKind], float] = {
    ("pothole", PlannerKind.RANDOM_SHOOTING): 0.024,
    ("pothole", PlannerKind.EFFECTIVE_ACTION): 0.014,
    ("halfcheetah", PlannerKind.RANDOM_SHOOTING): 0.042,
    ("halfcheetah", PlannerKind.EFFECTIVE_ACTION): 0.031,
}
"""Seconds per planning step (its share of the epoch's fine-tuning included), at the paper's
constants: the teacher epochs' wall times in ``data/table1`` (Pothole, 30 epochs: 24.4 and 13.8
ms) and ``data/cheetah-fig5`` / ``data/cheetah-fig9`` (HalfCheetah, 30 and 100 epochs: random
shooting 39.1 and 46.3 ms, the effective-action pool reading 27.8 and 34.7 ms; fine-tuning
grows with the aggregated data)."""
DEFAULT_FRESH_REPLANNING_SECONDS: dict[str, float] = {"pothole": 0.0135, "halfcheetah": 0.147}
"""Seconds per planning step of the effective-action planner under fresh re-planning
(``effective_action.replanning: fresh``, a new set per re-plan), at the paper's constants
otherwise: ``data/readings`` (Pothole, 30 epochs: 13.2-13.7 ms, as the pool reading's, since
few states need re-plans there) and ``data/cheetah-fig5`` (HalfCheetah, 30 epochs: 144.4-150.6
ms, 5.3 times the pool reading's: each of its about 7.8 re-plans per real step draws a set of
its own, where the pool reading adds 10 sequences to one)."""
DEFAULT_LEARNER_SECONDS: dict[str, float] = {"pothole": 0.00067, "halfcheetah": 0.00084}
"""Seconds per TRPO step (evaluation included)."""
FALLBACK_PLANNER_SECONDS, FALLBACK_LEARNER_SECONDS = 0.04, 0.001
PRETRAIN_SECONDS = 2.4e-5
"""Seconds per random sample per pretraining epoch (the model's pass over D_rand before the
first planning epoch, the random steps with it), for the default model (two hidden layers of
500, one thread): a run's time outside its teacher epochs and learner was 69-75 s for
HalfCheetah's 50,000 samples and 4 s for Pothole's 3,000 at 60 epochs (``data/cheetah-fig5``,
``data/table1``). Counting those samples at the planner's rate instead made a 30-epoch
HalfCheetah teacher twice as long as it is."""

CLONING_SECONDS_FIXED, CLONING_SECONDS_PER_BATCH = 0.85e-6, 2.97e-4
"""Behaviour cloning's CPU seconds per trained pair and epoch (its validation pass included)
are about ``CLONING_SECONDS_FIXED + CLONING_SECONDS_PER_BATCH / batch_size`` (the default
64x64 policy, one thread): ``benchmarks/transfer_cost.py`` measured 3.17, 1.99 and 1.43 µs at
batch 128, 256 and 512 on HalfCheetah's sizes (Pothole's: 3.17, 1.96, 1.37), the figures that
price the measured DAgger runs of ``data/cheetah-fig9-transfer`` within their range; repeated
under a sweep's load, the same benchmark gave up to 40% more (BENCHMARKS.md)."""
DEFAULT_LABEL_SECONDS: dict[tuple[str, PlannerKind], float] = {
    ("pothole", PlannerKind.RANDOM_SHOOTING): 0.023,
    ("pothole", PlannerKind.EFFECTIVE_ACTION): 0.025,
    ("halfcheetah", PlannerKind.RANDOM_SHOOTING): 0.022,
    ("halfcheetah", PlannerKind.EFFECTIVE_ACTION): 0.025,
}
"""Seconds per DAgger label (one plan from a visited state, no fine-tuning), at the paper's
constants: ``benchmarks/transfer_cost.py`` (21.9-25.0 ms per plan; up to 33 ms under load)."""
FALLBACK_LABEL_SECONDS = 0.025

_TEACHER_BUDGET = ("epochs", "steps_per_epoch", "pretrain_samples")
"""Teacher settings that set how many steps a run takes, not what one step costs."""


def random_samples(config: ExperimentConfig, task_pretrain_samples: int) -> int:
    """Random samples the model is pretrained on, D_rand (0 without a teacher)."""
    if config.method_record.planner is None:
        return 0
    pretrain = config.teacher.pretrain_samples
    return task_pretrain_samples if pretrain is None else pretrain


def pretrain_seconds(config: ExperimentConfig, task_pretrain_samples: int) -> float:
    """The model's pretraining on D_rand, by :data:`PRETRAIN_SECONDS`."""
    samples = random_samples(config, task_pretrain_samples)
    return samples * config.dynamics.pretrain_epochs * PRETRAIN_SECONDS


def planner_steps(config: ExperimentConfig) -> int:
    """Real steps the teacher plans: its epochs × steps per epoch (0 without a teacher)."""
    if config.method_record.planner is None:
        return 0
    return config.teacher.epochs * config.teacher.steps_per_epoch


def learner_steps(config: ExperimentConfig) -> int:
    """TRPO's steps (sb3 rounds up to whole rollouts)."""
    if not config.method_record.learner:
        return 0
    rollout = config.learner.n_steps * config.learner.n_envs
    return -(-config.learner.timesteps // rollout) * rollout


@dataclass(frozen=True)
class TransferSizes:
    """What a transfer run's cost depends on beyond its configuration: the task's defaults."""

    samples: int
    """The task's default of transferred samples (``transfer.samples: null``)."""
    horizon: int | None
    """The task's episode limit (steps; None: none), which bounds a DAgger rollout."""


def cloning_seconds(config: ExperimentConfig, sizes: TransferSizes) -> tuple[float, float]:
    """``(seconds, DAgger labels)`` of ``config``'s transfer stage: behaviour cloning's passes
    (the first fit and each DAgger refit on all pairs so far; the held-out share not trained
    on) at ``CLONING_SECONDS_FIXED + CLONING_SECONDS_PER_BATCH / batch`` per pair and epoch,
    and the number of states DAgger labels (each rollout counted at the task's horizon: an
    upper bound where episodes end early). (0, 0) for a run that clones nothing."""
    if not config.method_record.transfers:
        return 0.0, 0.0
    transfer = config.transfer
    wanted = transfer.samples if transfer.samples is not None else sizes.samples
    pairs = min(wanted, planner_steps(config))
    trained = 1.0 - transfer.validation_fraction
    per_pair = CLONING_SECONDS_FIXED + CLONING_SECONDS_PER_BATCH / transfer.batch_size
    pair_epochs = transfer.epochs * pairs
    refit_epochs = transfer.dagger_epochs if transfer.dagger_epochs is not None else transfer.epochs
    rollout = transfer.dagger_rollouts * (sizes.horizon or 1000)
    for iteration in range(1, transfer.dagger_iterations + 1):
        pair_epochs += refit_epochs * (pairs + iteration * rollout)
    labels = transfer.dagger_iterations * rollout
    return pair_epochs * trained * per_pair, float(labels)


def settings_key(config: ExperimentConfig) -> str:
    """Every setting but the seed and the experiment's name (as a run id): runs alike in it
    take about the same time."""
    return config.model_copy(update={"seed": 0, "experiment": "default"}).run_id()


def teacher_key(config: ExperimentConfig) -> str:
    """The settings a teacher step's cost depends on: the task and its options, the model, the
    planner's constants and the teacher's settings other than its budget of steps."""
    kind = config.method_record.planner
    values = config.model_dump(mode="json", warnings=False)
    teacher = {k: v for k, v in values["teacher"].items() if k not in _TEACHER_BUDGET}
    used = {
        "task": config.task,
        "task_options": config.task_options,
        "threads": config.threads,
        "dynamics": values["dynamics"],
        "teacher": teacher,
        "planner": values[kind.value] if kind is not None else None,
    }
    return json.dumps(used, sort_keys=True)


def learner_key(config: ExperimentConfig) -> str:
    """The settings a TRPO step's cost depends on: the task, its options and the learner's
    settings other than its number of steps."""
    learner = dict(config.model_dump(mode="json", warnings=False)["learner"])
    learner.pop("timesteps")
    used = {
        "task": config.task,
        "task_options": config.task_options,
        "threads": config.threads,
        "learner": learner,
    }
    return json.dumps(used, sort_keys=True)


@dataclass
class _Total:
    """Seconds (:func:`run_seconds`) and steps (or runs) summed over finished runs."""

    seconds: float = 0.0
    steps: float = 0.0
    runs: int = 0

    def add(self, seconds: float, steps: float) -> None:
        self.seconds += seconds
        self.steps += steps
        self.runs += 1


@dataclass
class Rates:
    """What the store's finished runs measured (:func:`rates_from`)."""

    same_settings: dict[str, _Total] = field(default_factory=dict)
    """:func:`settings_key` -> seconds over runs (``steps`` counts runs here)."""
    planner: dict[tuple[str, PlannerKind, str], _Total] = field(default_factory=dict)
    """(task, planner kind, :func:`teacher_key`) -> totals of teacher-only runs."""
    learner: dict[tuple[str, str], _Total] = field(default_factory=dict)
    """(task, :func:`learner_key`) -> totals of ``trpo`` runs."""

    def planner_rate(self, config: ExperimentConfig, kind: PlannerKind) -> tuple[float, str]:
        """Seconds per teacher step for ``config``'s teacher, and where the figure came from."""
        alike = self.planner.get((config.task, kind, teacher_key(config)))
        if alike is not None and alike.steps:
            return alike.seconds / alike.steps, f"{_runs(alike.runs)} with these teacher settings"
        # Then runs of other teacher settings under the same re-planning reading (fresh
        # re-planning costs several times the pool's per step), the task's measured default,
        # and runs of any reading.
        reading = _replanning(teacher_key(config))
        mine = {
            key: t for (task, k, key), t in self.planner.items() if (task, k) == (config.task, kind)
        }
        other = _pooled(t for key, t in mine.items() if _replanning(key) == reading)
        if other.steps:
            return other.seconds / other.steps, (
                f"{_runs(other.runs)} of other teacher settings, none of these: may be far off"
            )
        default, measured_at, label = _default_planner_seconds(config, kind)
        if measured_at is None:  # a task without measured defaults
            other = _pooled(mine.values())
            if other.steps:
                return other.seconds / other.steps, (
                    f"{_runs(other.runs)} of other teacher settings and re-planning, none of "
                    "these: may be far off"
                )
            return default, "fallback default, no rate measured for this task: may be far off"
        if teacher_key(config) == teacher_key(measured_at):
            return default, label
        if label == "default":
            return default, "default, of the paper's teacher settings, not these: may be far off"
        return default, (
            f"{label}, measured at the paper's other teacher settings, not these: may be far off"
        )

    def learner_rate(self, config: ExperimentConfig) -> tuple[float, str]:
        """Seconds per TRPO step for ``config``'s learner, and where the figure came from."""
        alike = self.learner.get((config.task, learner_key(config)))
        if alike is not None and alike.steps:
            return alike.seconds / alike.steps, f"{_runs(alike.runs)} with these learner settings"
        other = _pooled(t for (task, _), t in self.learner.items() if task == config.task)
        if other.steps:
            return other.seconds / other.steps, f"{_runs(other.runs)} of other learner settings"
        return DEFAULT_LEARNER_SECONDS.get(config.task, FALLBACK_LEARNER_SECONDS), "default"


def _replanning(key: str) -> str | None:
    """The re-planning reading in a :func:`teacher_key` (None for a planner without one)."""
    planner = json.loads(key)["planner"]
    return planner.get("replanning") if isinstance(planner, dict) else None


def _default_planner_seconds(
    config: ExperimentConfig, kind: PlannerKind
) -> tuple[float, ExperimentConfig | None, str]:
    """The default seconds per planning step for ``config``'s teacher, the configuration that
    default was measured at (the paper's teacher, or its fresh re-planning reading; None for
    the fallback of a task without measured defaults), and its label."""
    paper = ExperimentConfig(task=config.task, method=config.method, threads=config.threads)
    fresh = kind == PlannerKind.EFFECTIVE_ACTION and config.effective_action.replanning == "fresh"
    if fresh and config.task in DEFAULT_FRESH_REPLANNING_SECONDS:
        reading = paper.model_copy(
            update={
                "effective_action": paper.effective_action.model_copy(
                    update={"replanning": "fresh"}
                )
            }
        )
        return (
            DEFAULT_FRESH_REPLANNING_SECONDS[config.task],
            reading,
            "default of fresh re-planning",
        )
    if (config.task, kind) not in DEFAULT_PLANNER_SECONDS:
        return FALLBACK_PLANNER_SECONDS, None, "default"
    return DEFAULT_PLANNER_SECONDS[(config.task, kind)], paper, "default"


def _runs(count: int) -> str:
    return f"{count} run" if count == 1 else f"{count} runs"


def _pooled(totals: Iterable[_Total]) -> _Total:
    pooled = _Total()
    for total in totals:
        pooled.seconds += total.seconds
        pooled.steps += total.steps
        pooled.runs += total.runs
    return pooled


def run_seconds(run: pd.Series) -> float:
    """A finished run's CPU seconds (``cpu_time_s``) where it recorded them, else its wall
    time (runs written before ``cpu_time_s``): the CPU time does not grow with other work on
    the machine, the wall time does."""
    cpu = run.get("cpu_time_s")
    if cpu is not None and pd.notna(cpu) and float(cpu) > 0:
        return float(cpu)
    wall = run.get("wall_time_s")
    return float(wall) if wall is not None and pd.notna(wall) else float("nan")


def rates_from(runs: pd.DataFrame, pretrain_samples: dict[str, int]) -> Rates:
    """Rates measured on the finished runs of ``runs`` (the store's ``runs`` table). Where runs
    with CPU seconds and runs with a wall time only measure the same figure, the wall times are
    left out: load on the machine stretched them (twice the CPU time, for the HalfCheetah TRPO
    runs made beside other work)."""
    rates = Rates()
    finished = [run for _, run in runs[runs["status"] == "ok"].iterrows()]
    finished.sort(key=lambda run: not _has_cpu_seconds(run))  # CPU-measured runs first
    measured_in_cpu: set[tuple[str, object]] = set()

    def add(
        table: str, totals: dict[Any, _Total], key: Any, seconds: float, steps: float, cpu: bool
    ) -> None:
        if cpu:
            measured_in_cpu.add((table, key))
        elif (table, key) in measured_in_cpu:
            return
        totals.setdefault(key, _Total()).add(seconds, steps)

    for run in finished:
        seconds = run_seconds(run)
        if not seconds > 0:  # a missing or zero time measures nothing
            continue
        try:
            config = ExperimentConfig.from_stored(str(run["config"]))
        except ValueError:
            continue
        cpu = _has_cpu_seconds(run)
        add("same", rates.same_settings, settings_key(config), seconds, 1, cpu)
        method = config.method_record
        if method.planner is not None and not method.learner:
            steps = planner_steps(config)
            planning = seconds - pretrain_seconds(config, pretrain_samples.get(config.task, 0))
            if steps == 0 or planning <= 0:  # no planning step, or none the figure can see
                continue
            key = (config.task, method.planner, teacher_key(config))
            add("planner", rates.planner, key, planning, steps, cpu)
        elif method.planner is None and method.learner:
            key2 = (config.task, learner_key(config))
            add("learner", rates.learner, key2, seconds, learner_steps(config), cpu)
    return rates


def _has_cpu_seconds(run: pd.Series) -> bool:
    cpu = run.get("cpu_time_s")
    return cpu is not None and bool(pd.notna(cpu)) and float(cpu) > 0


def estimate_seconds(
    config: ExperimentConfig,
    rates: Rates,
    task_pretrain_samples: int,
    teacher_shared: bool = False,
    transfer_sizes: TransferSizes | None = None,
) -> tuple[float, list[str]]:
    """The estimated CPU seconds of one run, and where its figures came from.

    ``transfer_sizes``: the task's transfer defaults; None leaves the transfer stage unpriced
    (a run priced by its parts then counts its teacher and learner only).

    ``teacher_shared``: the run takes its teacher from the store (:mod:`mbtrpo.run.teachers`: one
    there already, or made by an earlier run of the sweep), so its teacher part counts zero and
    the rest is priced by its parts (the same settings' mean time would count a teacher)."""
    alike = rates.same_settings.get(settings_key(config))
    if alike is not None and alike.runs and not teacher_shared:
        mean = alike.seconds / alike.runs
        return mean, [
            f"{config.method} on {config.task}: the mean time of the finished runs with "
            "the same settings but the seed"
        ]
    seconds, sources = 0.0, []
    kind = config.method_record.planner
    if kind is not None and teacher_shared:
        sources.append(f"{kind.value} teacher on {config.task}: shared, 0 s")
    elif kind is not None:
        rate, source = rates.planner_rate(config, kind)
        seconds += pretrain_seconds(config, task_pretrain_samples)
        seconds += planner_steps(config) * rate
        sources.append(f"{kind.value} on {config.task}: {rate * 1000:.1f} ms/step ({source})")
        if random_samples(config, task_pretrain_samples):
            sources.append(
                f"pretraining on {config.task}: {PRETRAIN_SECONDS * 1000:.3f} ms per random "
                "sample and epoch (default)"
            )
    if transfer_sizes is not None and config.method_record.transfers:
        cloning, labels = cloning_seconds(config, transfer_sizes)
        seconds += cloning
        sources.append(
            f"behaviour cloning on {config.task}: {cloning:.0f} s at batch "
            f"{config.transfer.batch_size} (default, benchmarks/transfer_cost.py)"
        )
        if labels and kind is not None:
            label_rate = DEFAULT_LABEL_SECONDS.get((config.task, kind), FALLBACK_LABEL_SECONDS)
            seconds += labels * label_rate
            sources.append(
                f"DAgger labels on {config.task}: {label_rate * 1000:.0f} ms per state by the "
                f"{kind.value} planner, at most {labels:.0f} states (default)"
            )
    if config.method_record.learner:
        rate, source = rates.learner_rate(config)
        seconds += learner_steps(config) * rate
        sources.append(f"TRPO on {config.task}: {rate * 1000:.2f} ms/step ({source})")
    return seconds, sources
