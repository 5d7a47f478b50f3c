"""How the learners end: per task that names gaits, how many learners of each variant end in
each gait, counted from their episodes rather than guessed from their returns.

A task names its gaits with :attr:`~mbtrpo.tasks.base.Task.gait`, a rule from one episode's
stored behaviour measures to a word (HalfCheetah: ``upright``, ``nose-down``, ``flipped`` — on
its back —, ``still``, ...; :func:`~mbtrpo.tasks.halfcheetah.halfcheetah_gait`). For every
learner run (TRPO from scratch, MB-MF, MB-TRPO) of such a task the section takes the
deterministic episodes of its **last evaluation** (``episodes`` stage ``evaluation``, the
largest ``evaluation`` index) and names each episode's gait; the run's gait is the one more
than half of those episodes show, else ``mixed``. Per variant (and setting, as
:mod:`mbtrpo.report.inheritance` groups them) the section counts runs per gait, gives the mean
final return of the runs in each gait, and, for a transfer variant, the gaits of the teacher's
episodes that its clone started from — so that a learner that ends in its teacher's gait is
seen as such.

Runs stored before the learner's evaluation episodes carried behaviour measures have none: they
are named in a note and counted nowhere. ``gaits.csv`` has one row per run.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.method_table import METHODS
from mbtrpo.report.document import Block, Heading, Paragraph, Table
from mbtrpo.report.inheritance import (
    behaviour_table,
    groups_of,
    protocol_episodes,
    stage_episodes,
    started_from,
)
from mbtrpo.report.load import ReportData, Selection
from mbtrpo.report.sections import notes_blocks, runs_behind
from mbtrpo.results.records import Stage
from mbtrpo.tasks import task_gaits
from mbtrpo.tasks.base import Task

SECTION = "How the learners end"
CSV_NAME = "gaits.csv"
"""One row per learner run: its gait, its last evaluation's episodes per gait, its final return."""
MIXED = "mixed"
"""A run whose last evaluation shows no gait in more than half of its episodes."""
UNKNOWN = "unknown"
"""An episode whose measures the task's rule cannot name."""
NOTE = (
    "How each learner moves at its last evaluation, named by the task's gait rule from the "
    "behaviour measures of each deterministic evaluation episode (a task without such a rule "
    "has no table here). A run's gait is the one more than half of its last evaluation's "
    "episodes show, else `mixed`. Per variant: the runs in each gait (of the seeds shown), the "
    "mean final return (the mean of those episodes' returns) of the runs in each gait, and for "
    "a transfer variant the gaits of the teacher's episodes that its clone started from."
)


@dataclass(frozen=True)
class RunGait:
    """One learner run's last evaluation, named."""

    task: str
    variant: str
    seed: int
    run_id: str
    gait: str
    episodes: dict[str, int]
    """Episodes of the last evaluation per gait (``unknown``: measures that cannot tell)."""
    final_return: float
    """Mean return of those episodes."""
    teacher: dict[str, int]
    """The gaits of the teacher's episodes its clone started from (empty for TRPO)."""


@dataclass(frozen=True)
class GaitGroup:
    """One variant's runs on one task, with the task's gait rule."""

    selection: Selection
    task: Task
    runs: list[RunGait]
    unmeasured: list[str]
    """Run ids of the selection whose last evaluation carries no behaviour measures."""


def _named(task: Task, episodes: pd.DataFrame) -> Counter[str]:
    """Episodes per gait by ``task``'s rule; ``unknown`` where it cannot tell, or where a
    user's rule fails or names no word (a display must never end the report)."""
    assert task.gait is not None
    counts: Counter[str] = Counter()
    measures = behaviour_table(episodes)
    for _, row in measures.iterrows():
        known = {str(key): float(value) for key, value in row.items() if math.isfinite(value)}
        try:
            gait = task.gait(known)
        except Exception:  # a user's rule, on measures it did not expect
            gait = None
        counts[gait if isinstance(gait, str) and gait else UNKNOWN] += 1
    return counts


def majority_gait(counts: Counter[str]) -> str:
    """A run's gait from its episodes' gait counts: the one more than half of them show, else
    ``mixed`` (``unknown`` never wins)."""
    total = sum(counts.values())
    gait, most = counts.most_common(1)[0]
    return gait if most * 2 > total and gait != UNKNOWN else MIXED


def _run_gaits(
    data: ReportData, selection: Selection, task: Task
) -> tuple[list[RunGait], list[str]]:
    evaluation = protocol_episodes(
        stage_episodes(data, Stage.EVALUATION, selection.run_ids), "deterministic"
    )
    transfers = METHODS[selection.method].transfers
    teacher = evaluation.iloc[:0]  # TRPO from scratch has no teacher
    if transfers:
        played = protocol_episodes(
            stage_episodes(data, Stage.CLONE, selection.run_ids), "deterministic"
        )
        teacher = started_from(stage_episodes(data, Stage.TEACHER, selection.run_ids), played)
    found, unmeasured = [], []
    for run_id, seed in zip(selection.run_ids, selection.seeds, strict=True):
        own = evaluation[evaluation["run_id"] == run_id]
        if "evaluation" in own and not own.empty:
            own = own[own["evaluation"] == own["evaluation"].max()]
        measures = behaviour_table(own)
        if own.empty or measures.empty or measures.isna().all().all():
            unmeasured.append(run_id)
            continue
        counts = _named(task, own)
        teacher_counts = _named(task, teacher[teacher["run_id"] == run_id]) if transfers else {}
        found.append(
            RunGait(
                task=selection.task,
                variant=selection.label,
                seed=seed,
                run_id=run_id,
                gait=majority_gait(counts),
                episodes=dict(counts),
                final_return=float(own["episode_return"].mean()),
                teacher=dict(teacher_counts),
            )
        )
    return found, unmeasured


def gait_groups(data: ReportData) -> list[GaitGroup]:
    """Every learner variant of every task that names gaits, with its runs' gaits."""
    learners = data.runs[
        [METHODS[str(m)].learner if str(m) in METHODS else False for m in data.runs["method"]]
    ]
    groups = []
    for group in groups_of(data, learners):
        first = group.selection.runs.iloc[0]
        config = ExperimentConfig.from_stored(str(first["config"]))
        task = task_gaits(config.task, config.task_options)
        if task is None:
            continue
        runs, unmeasured = _run_gaits(data, group.selection, task)
        groups.append(GaitGroup(group.selection, task, runs, unmeasured))
    return groups


def _order(groups: list[GaitGroup]) -> list[str]:
    """The gaits any run or teacher episode shows, in the task's order, then ``mixed``."""
    seen = {run.gait for g in groups for run in g.runs}
    seen |= {gait for g in groups for run in g.runs for gait in (*run.episodes, *run.teacher)}
    declared = list(groups[0].task.gaits) if groups else []
    extra = sorted(seen - set(declared) - {MIXED, UNKNOWN})
    return [g for g in [*declared, *extra, MIXED, UNKNOWN] if g in seen]


def _counts_text(counts: Counter[str] | dict[str, int], order: list[str]) -> str:
    total = sum(counts.values())
    if total == 0:
        return "–"
    return ", ".join(f"{g} {counts[g]}/{total}" for g in order if counts.get(g))


def gaits_table(groups: list[GaitGroup]) -> pd.DataFrame:
    """One row per variant of one task: seeds, runs per gait, final return per gait, the
    teacher's episodes per gait."""
    order = _order(groups)
    rows = []
    for group in groups:
        runs = group.runs
        per_gait = Counter(run.gait for run in runs)
        row: dict[str, object] = {
            "variant": group.selection.label,
            "seeds": ", ".join(str(run.seed) for run in runs) or "–",
        }
        for gait in order:
            if gait != UNKNOWN:
                row[f"runs {gait}"] = per_gait.get(gait, 0)
        returns = []
        for gait in order:
            of_gait = [run.final_return for run in runs if run.gait == gait]
            if of_gait:
                returns.append(f"{gait} {sum(of_gait) / len(of_gait):.1f}")
        row["final return by gait (mean over its runs)"] = "; ".join(returns) or "–"
        episodes: Counter[str] = Counter()
        for run in runs:
            episodes.update(run.episodes)
        row["episodes per gait (last evaluations)"] = _counts_text(episodes, order)
        teacher: Counter[str] = Counter()
        for run in runs:
            teacher.update(run.teacher)
        row["teacher's episodes the clone started from"] = _counts_text(teacher, order)
        rows.append(row)
    return pd.DataFrame(rows)


def gait_blocks(groups: list[GaitGroup]) -> list[Block]:
    """The section: per task a table of :func:`gaits_table`, the runs behind it, and notes."""
    if not groups:
        return []
    blocks: list[Block] = [Heading(SECTION, 2), Paragraph(NOTE)]
    for task in sorted({g.selection.task for g in groups}):
        on_task = [g for g in groups if g.selection.task == task]
        blocks += [Heading(f"{SECTION} on {task}", 3)]
        counted = [g for g in on_task if g.runs]
        if counted:  # a table of dashes says less than the note below
            caption = f"Learners per gait at the last evaluation, {task}"
            blocks.append(Table(gaits_table(counted), caption))
        unmeasured = [
            f"{g.selection.label}: {len(g.unmeasured)} run(s) stored before the learner's "
            "evaluation episodes carried behaviour measures, not counted "
            f"({', '.join(g.unmeasured)})"
            for g in on_task
            if g.unmeasured
        ]
        blocks += notes_blocks(unmeasured)
        blocks += runs_behind([g.selection for g in on_task])
    return blocks


def write_gaits(groups: list[GaitGroup], out_dir: Path) -> None:
    """``gaits.csv`` (:data:`CSV_NAME`) into ``out_dir``: one row per counted run; nothing
    when no run was counted."""
    rows = [
        {
            "task": run.task,
            "variant": run.variant,
            "seed": run.seed,
            "run_id": run.run_id,
            "gait": run.gait,
            "episodes": json.dumps(run.episodes, sort_keys=True),
            "final_return": run.final_return,
            "teacher_episodes": json.dumps(run.teacher, sort_keys=True),
        }
        for group in groups
        for run in group.runs
    ]
    if rows:
        pd.DataFrame(rows).to_csv(out_dir / CSV_NAME, index=False)
