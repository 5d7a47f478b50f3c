"""What the clone inherited: per task and variant, how much of its teacher's return the clone
keeps, how well it fits its labels, and how it behaves beside its teacher and TRPO's untrained
policy.

Every transfer run (MB-MF, MB-TRPO) of the current code measures its clone — the warm-started
TRPO policy before any update — from the start states of the teacher's last
``learner.eval_episodes`` episodes, over the teacher's horizon (:mod:`mbtrpo.core.inheritance`):

- ``curves``, stage ``clone`` (one row per run): the clone's return with its mean action
  (``eval_return_mean``) and with actions drawn from its Gaussian
  (``eval_stochastic_return_mean``), the teacher's own return on those episodes
  (``teacher_return_mean``), the **retention** (clone / teacher, NaN where the teacher's return
  is ≤ 0) of both, and the BC fit's **explained variance** of the labels on held-out pairs
  (1 perfect, 0 no better than the mean action), overall and per action dimension;
- ``curves``, stage ``dagger``: per DAgger iteration the mean return of the clone's rollouts
  and the refit's explained variance;
- ``episodes``: the clone's episodes (stage ``clone``, with the teacher episode each began
  from), the teacher's, and the learner's evaluation episodes (stage ``evaluation``), each with
  the task's ``behaviour`` measures (a JSON object; HalfCheetah: forward speed, pitch, flipped
  fraction; Pothole: pothole steps, wall contacts, the side of the largest pothole).

The section compares, per variant: the retention and the fit; and the return and behaviour of
three policies — the teacher on the episodes the clone started from, the clone's deterministic
episodes, and TRPO's untrained policy (the ``trpo`` runs' first evaluation, learner step 0).

Seeds are the unit: a run gives one value per measure (a behaviour: the mean over its
episodes; the side of the largest pothole: the share of its episodes on each side), and the
section shows mean ± std over seeds; ``inheritance.csv`` has every number. A variant is
:class:`~mbtrpo.report.variants.Variant`'s label; settings of one variant that differ (say
``transfer.samples``) are never averaged together: each is a row, named apart by the settings
that differ (as ``mbtrpo summary`` does). Runs stored before the measurement have no ``clone``
row: the section says the store predates it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.method_table import METHODS, TRPO
from mbtrpo.report.load import ReportData, Selection, one_setting
from mbtrpo.report.variants import Variant, distinguishing
from mbtrpo.results.records import Stage

SECTION = "What the clone inherited"
CSV_NAME = "inheritance.csv"
"""The section's numbers, beside report.md: one row per task, variant, policy and quantity."""

TEACHER, CLONE, UNTRAINED = "teacher", "clone", "TRPO untrained"
"""The policies compared: the teacher on the episodes the clone started from, the clone, and
TRPO's untrained policy (its first evaluation)."""
RETENTION, STOCHASTIC_RETENTION = "retention", "stochastic retention"
EXPLAINED_VARIANCE = "explained variance"
RETURN, DRAWN_RETURN = "return", "return, drawn actions"
BEHAVIOUR = "behaviour: "
"""Prefix of the behaviour quantities (``behaviour: wall_contacts``): a task's keys are its own
and may be any words."""

SIDE_KEY = "large_pothole_side"
"""The behaviour measure shown as shares of episodes per side rather than as a mean."""
SIDES: tuple[tuple[float, str], ...] = ((1.0, "left"), (-1.0, "right"), (0.0, "through"))
NOT_REACHED = "not reached"
"""The side of an episode that never came as far as the largest pothole (stored as null)."""

NO_TRANSFER = "No transfer runs (MB-MF, MB-TRPO) in the store: nothing was cloned."
PREDATES = (
    "**Not measured: the store predates the measurement.** Its {runs} transfer runs (MB-MF, "
    "MB-TRPO) were stored before the clone's inheritance was measured (they have no `clone` "
    "rows in `curves`): run them again with the current code to measure retention, explained "
    "variance and behaviour."
)
NOTE = (
    "What each transfer run's clone (the warm-started TRPO policy, before any update) inherited "
    "from its teacher, played from the start states of the teacher's last "
    "`learner.eval_episodes` episodes over the teacher's horizon. Retention: the clone's mean "
    "return with its mean action over the teacher's mean return on those episodes (stochastic: "
    "with actions drawn from the clone's Gaussian); a run whose teacher's return is ≤ 0, or "
    "whose teacher finished no episode, has none ('n of m seeds'). Explained variance: the share "
    "of the labels' variance on held-out pairs that the behaviour-cloning fit explains (1 "
    "perfect, 0 no better than the mean action; negative: worse; after DAgger, its last refit), "
    "overall and per action dimension. Variants are the methods with their compared switches "
    "(no DAgger mark: behaviour cloning alone); settings of one variant that differ are rows "
    "of their own, named by the settings in brackets. Each cell is the mean ± std over seeds "
    "(one value per run). The second table sets side by side the teacher on the episodes the "
    "clone started from, the clone's deterministic episodes from the same start states, and "
    "TRPO's untrained policy (the `trpo` runs' first evaluation, at learner step 0, with the "
    "transfer's task options): its return, and the task's behaviour measures as means over a "
    "run's episodes (`large_pothole_side`: the share of a run's episodes that pass the "
    "largest pothole on the left of start→goal, on the right, through it, or never reach it). "
    "TRPO's evaluation starts from its evaluation environment's resets, the same states as the "
    "teacher's only where the task always starts alike (Pothole)."
)


@dataclass(frozen=True)
class Group:
    """One variant's transfer runs that measured their clone (one setting, one run per seed),
    and the TRPO runs whose untrained policy they are set beside."""

    selection: Selection
    """Labelled with the variant's label; with the differing settings in brackets where
    several settings share it."""
    untrained: Selection
    """TRPO from scratch with the same task options, default otherwise (may be empty)."""

    @property
    def task(self) -> str:
        return self.selection.task

    @property
    def name(self) -> str:
        return self.selection.label


@dataclass(frozen=True)
class Inheritance:
    """The section's content: its groups and their numbers."""

    groups: list[Group]
    numbers: pd.DataFrame
    """One row per task, variant, policy and quantity: mean and std over seeds (std NaN for
    one), n (the seeds with a value) and those seeds."""
    transfer_runs: int
    """Finished transfer runs in the store, measured or not."""
    notes: list[str]
    """What is left out: runs that predate the measurement, TRPO runs that are missing."""


# ---------------------------------------------------------------------------------------------
# Which runs: transfer runs with a clone row, grouped by variant and setting


def _is_transfer(method: str) -> bool:
    record = METHODS.get(method)
    return record is not None and record.transfers


def measured_run_ids(data: ReportData) -> set[str]:
    """The runs with a ``clone`` row in ``curves`` (stored by the current code)."""
    curves = data.curves
    return {str(run_id) for run_id in curves.loc[curves["stage"] == Stage.CLONE, "run_id"]}


def _one_per_seed(runs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``runs`` (of one setting) with one run per seed, the latest, sorted by seed; and the
    repeated ones."""
    chosen = runs.sort_values("finished_at").drop_duplicates("seed", keep="last")
    chosen = chosen.sort_values("seed").reset_index(drop=True)
    return chosen, runs[~runs["run_id"].isin(set(chosen["run_id"]))]


def _untrained(data: ReportData, task: str, variant: Variant) -> Selection:
    """TRPO from scratch on ``task`` with ``variant``'s task options, every other switch at its
    default: one setting, one run per seed (:func:`~mbtrpo.report.load.one_setting`)."""
    wanted = dataclasses.replace(Variant.default(TRPO.name), task_options=variant.task_options)
    runs = data.runs
    match = (runs["task"] == task) & (runs["method"] == TRPO.name)
    match &= pd.Series([v == wanted for v in runs["variant"]], index=runs.index, dtype=bool)
    chosen, excluded = one_setting(runs[match])
    return Selection(task, TRPO.name, wanted.label, chosen, excluded)


def groups_of(data: ReportData, runs: pd.DataFrame) -> list[Group]:
    """Per task, per variant label and setting: ``runs`` (rows of ``data.runs``: the measured
    transfer runs here, every learner run for :mod:`mbtrpo.report.gaits`), one per seed, each
    with the TRPO runs beside it (:func:`_untrained`)."""
    groups = []
    for task in sorted(set(runs["task"])):
        on_task = runs[runs["task"] == task]
        labels = pd.Series([v.label for v in on_task["variant"]], index=on_task.index)
        for label in sorted(set(labels)):
            of_label = on_task[labels == label]
            settings = sorted(set(of_label["setting"]))
            first = [of_label[of_label["setting"] == s].iloc[0] for s in settings]
            configs = [ExperimentConfig.from_stored(str(run["config"])) for run in first]
            apart = distinguishing(configs) if len(settings) > 1 else [""]
            for setting, run, words in zip(settings, first, apart, strict=True):
                chosen, repeated = _one_per_seed(of_label[of_label["setting"] == setting])
                name = f"{label} [{words}]" if words else label
                selection = Selection(task, str(run["method"]), name, chosen, repeated)
                untrained = _untrained(data, task, run["variant"])
                groups.append(Group(selection, untrained))
    return groups


# ---------------------------------------------------------------------------------------------
# Per-run values (a Series indexed by seed) and their summary over seeds


def _floats(frame: pd.DataFrame, column: str) -> pd.Series:
    """``frame[column]`` as floats; all NaN where the store predates the column."""
    if column not in frame:
        return pd.Series(np.nan, index=frame.index, dtype=float)
    return pd.to_numeric(frame[column], errors="coerce").astype(float)


def _by_seed(selection: Selection, per_run: pd.Series) -> pd.Series:
    """``per_run`` (values indexed by run id) as one value per seed of ``selection``, NaN for a
    run without one."""
    values = per_run.reindex(selection.run_ids).to_numpy(float)
    return pd.Series(values, index=selection.seeds, dtype=float)


def _row(who: Selection, policy: str, quantity: str, values: pd.Series) -> dict[str, object]:
    """One row of the numbers, for the variant ``who.label`` on ``who.task``: ``values`` (one
    per seed) summarised over their finite ones."""
    finite = values[np.isfinite(values.to_numpy(float))]
    n = len(finite)
    return {
        "task": who.task,
        "variant": who.label,
        "policy": policy,
        "quantity": quantity,
        "mean": float(finite.mean()) if n else math.nan,
        "std": float(finite.std(ddof=1)) if n > 1 else math.nan,
        "n": n,
        "seeds": ", ".join(str(int(seed)) for seed in finite.index),
    }


def _last_per_run(rows: pd.DataFrame) -> pd.DataFrame:
    """``rows`` indexed by run id, the last row of each run."""
    return rows.drop_duplicates("run_id", keep="last").set_index("run_id")


def _per_dimension(texts: pd.Series) -> pd.DataFrame:
    """JSON lists (one per run, indexed by run id) as one column per dimension; a text that is
    no list of numbers gives NaN."""
    lists = [_number_list(text) for text in texts]
    return pd.DataFrame(lists, index=texts.index, dtype=float)


def _number_list(text: object) -> list[float]:
    try:
        value = json.loads(text) if isinstance(text, str) else None
    except (ValueError, RecursionError):
        return []
    return [_number(v) for v in value] if isinstance(value, list) else []


def _number(value: object) -> float:
    """A JSON value as a float; null and anything that is no number as NaN."""
    if isinstance(value, bool | int | float):
        return float(value)
    return math.nan


def behaviour_table(episodes: pd.DataFrame) -> pd.DataFrame:
    """One row per episode (indexed as ``episodes``), one column per behaviour key; NaN where
    an episode has no such key, a null, or no behaviour at all."""
    parsed = []
    column = episodes["behaviour"] if "behaviour" in episodes else [None] * len(episodes)
    for text in column:
        try:
            value = json.loads(text) if isinstance(text, str) else None
        except (ValueError, RecursionError):
            value = None
        items = value.items() if isinstance(value, dict) else ()
        parsed.append({str(key): _number(v) for key, v in items})
    return pd.DataFrame(parsed, index=episodes.index, dtype=float)


def stage_episodes(data: ReportData, stage: Stage, run_ids: Iterable[str]) -> pd.DataFrame:
    table = data.episodes
    return table[(table["stage"] == stage) & table["run_id"].isin(set(run_ids))]


def protocol_episodes(episodes: pd.DataFrame, protocol: str) -> pd.DataFrame:
    if "protocol" not in episodes:
        return episodes.iloc[:0]
    return episodes[episodes["protocol"] == protocol]


def _behaviour_rows(
    selection: Selection, policy: str, episodes: pd.DataFrame
) -> list[dict[str, object]]:
    """Per behaviour key the mean over each run's ``episodes``; for :data:`SIDE_KEY` the share of
    each run's episodes per side. Each summarised over the seeds of ``selection``; quantities
    named :data:`BEHAVIOUR` + key (+ ``: side``)."""
    behaviours = behaviour_table(episodes)
    run_ids = episodes["run_id"].astype(str).to_numpy()
    rows = []
    for key in behaviours.columns:
        if key == SIDE_KEY:
            continue
        per_run = behaviours[key].groupby(run_ids).mean()
        rows.append(_row(selection, policy, BEHAVIOUR + key, _by_seed(selection, per_run)))
    if SIDE_KEY in behaviours:
        side = behaviours[SIDE_KEY]
        for value, word in (*SIDES, (math.nan, NOT_REACHED)):
            on_side = side.isna() if math.isnan(value) else side == value
            per_run = on_side.astype(float).groupby(run_ids).mean()
            quantity = f"{BEHAVIOUR}{SIDE_KEY}: {word}"
            rows.append(_row(selection, policy, quantity, _by_seed(selection, per_run)))
    return rows


# ---------------------------------------------------------------------------------------------
# The numbers of one group, and of one TRPO baseline


def _clone_rows(data: ReportData, group: Group) -> list[dict[str, object]]:
    """Retention, explained variance (overall, per dimension), DAgger per iteration, and the
    clone's and its teacher's returns and behaviour."""
    selection = group.selection
    curves = data.curves[data.curves["run_id"].isin(set(selection.run_ids))]
    clone = _last_per_run(curves[curves["stage"] == Stage.CLONE])
    rows = [
        _row(selection, CLONE, RETENTION, _by_seed(selection, _floats(clone, "retention"))),
        _row(
            selection,
            CLONE,
            STOCHASTIC_RETENTION,
            _by_seed(selection, _floats(clone, "stochastic_retention")),
        ),
        _row(
            selection,
            CLONE,
            EXPLAINED_VARIANCE,
            _by_seed(selection, _floats(clone, "explained_variance")),
        ),
    ]
    if "explained_variance_per_dim" in clone:
        dims = _per_dimension(clone["explained_variance_per_dim"])
        for dim in dims.columns:
            quantity = f"{EXPLAINED_VARIANCE}, dimension {dim}"
            rows.append(_row(selection, CLONE, quantity, _by_seed(selection, dims[dim])))
    dagger = curves[curves["stage"] == Stage.DAGGER]
    for iteration in sorted({int(step) for step in _floats(dagger, "step").dropna()}):
        at = _last_per_run(dagger[dagger["step"] == iteration])
        rollouts = _by_seed(selection, _floats(at, "reward"))
        fitted = _by_seed(selection, _floats(at, "explained_variance"))
        rows.append(
            _row(selection, CLONE, f"DAgger iteration {iteration}: rollout return", rollouts)
        )
        rows.append(
            _row(selection, CLONE, f"DAgger iteration {iteration}: {EXPLAINED_VARIANCE}", fitted)
        )

    rows.append(
        _row(selection, TEACHER, RETURN, _by_seed(selection, _floats(clone, "teacher_return_mean")))
    )
    rows.append(
        _row(selection, CLONE, RETURN, _by_seed(selection, _floats(clone, "eval_return_mean")))
    )
    drawn = _floats(clone, "eval_stochastic_return_mean")
    rows.append(_row(selection, CLONE, DRAWN_RETURN, _by_seed(selection, drawn)))

    clone_episodes = stage_episodes(data, Stage.CLONE, selection.run_ids)
    played = protocol_episodes(clone_episodes, "deterministic")
    teacher = started_from(stage_episodes(data, Stage.TEACHER, selection.run_ids), played)
    rows += _behaviour_rows(selection, TEACHER, teacher)
    rows += _behaviour_rows(selection, CLONE, played)
    return rows


def started_from(teacher: pd.DataFrame, played: pd.DataFrame) -> pd.DataFrame:
    """The teacher episodes (rows of ``teacher``) whose start states the clone's episodes
    (``played``) began from: the same run, ``episode`` = the clone episode's
    ``teacher_episode``."""
    started = {
        (run_id, index)
        for run_id, index in zip(
            played["run_id"].astype(str), _floats(played, "teacher_episode"), strict=True
        )
        if math.isfinite(index)
    }
    keys = zip(teacher["run_id"].astype(str), _floats(teacher, "episode"), strict=True)
    # A boolean array, not a list: an empty list would select no columns instead of no rows.
    return teacher[np.array([key in started for key in keys], dtype=bool)]


def _untrained_rows(data: ReportData, untrained: Selection) -> list[dict[str, object]]:
    """TRPO's untrained policy: the returns of its first evaluation (learner step 0) and the
    behaviour of that evaluation's deterministic episodes."""
    curves = data.curves[data.curves["run_id"].isin(set(untrained.run_ids))]
    first = _last_per_run(curves[(curves["stage"] == Stage.LEARNER) & (curves["step"] == 0)])
    evaluation = stage_episodes(data, Stage.EVALUATION, untrained.run_ids)
    if "evaluation" in evaluation:
        evaluation = evaluation[evaluation["evaluation"] == 0]
    return [
        _row(untrained, UNTRAINED, RETURN, _by_seed(untrained, _floats(first, "eval_return_mean"))),
        _row(
            untrained,
            UNTRAINED,
            DRAWN_RETURN,
            _by_seed(untrained, _floats(first, "eval_stochastic_return_mean")),
        ),
        *_behaviour_rows(untrained, UNTRAINED, protocol_episodes(evaluation, "deterministic")),
    ]


COLUMNS = ["task", "variant", "policy", "quantity", "mean", "std", "n", "seeds"]


def inheritance(data: ReportData) -> Inheritance:
    """The section's groups and numbers (empty where the store has no measured transfer run)."""
    transfer = data.runs[[_is_transfer(str(m)) for m in data.runs["method"]]]
    measured = measured_run_ids(data)
    groups = groups_of(data, transfer[transfer["run_id"].isin(measured)])
    rows: list[dict[str, object]] = []
    baselines: dict[tuple[str, str], Selection] = {}
    for group in groups:
        if not group.untrained.empty:
            baselines.setdefault((group.task, group.untrained.label), group.untrained)
    for selection in baselines.values():
        rows += _untrained_rows(data, selection)
    for group in groups:
        rows += _clone_rows(data, group)
    notes = []
    unmeasured = transfer[~transfer["run_id"].isin(measured)]
    if groups and not unmeasured.empty:
        counts = pd.Series([v.label for v in unmeasured["variant"]]).value_counts().sort_index()
        listed = ", ".join(f"{label} ({count})" for label, count in counts.items())
        count = len(unmeasured)
        runs = "1 transfer run predates" if count == 1 else f"{count} transfer runs predate"
        notes.append(f"{runs} the measurement (no `clone` row), left out: {listed}")
    for group in groups:
        if group.untrained.empty:
            notes.append(
                f"{group.task}, {group.name}: no `trpo` runs with its task options and default "
                "switches: no untrained policy beside it"
            )
    numbers = pd.DataFrame(rows, columns=COLUMNS)
    return Inheritance(groups, numbers, len(transfer), list(dict.fromkeys(notes)))


def write_inheritance(result: Inheritance, out_dir: Path) -> None:
    """``inheritance.csv`` (:data:`CSV_NAME`) into ``out_dir``; nothing when nothing was
    measured."""
    if not result.numbers.empty:
        result.numbers.to_csv(out_dir / CSV_NAME, index=False)
