"""The report's "What the clone inherited" as tables: per task, the clone's fit (retention,
explained variance, DAgger's iterations) and the policies' returns and behaviour (teacher,
clone, TRPO's untrained policy), from :func:`mbtrpo.report.inheritance.inheritance`'s numbers.
"""

from __future__ import annotations

import pandas as pd

from mbtrpo.report.document import Block, Heading, Paragraph, Table
from mbtrpo.report.inheritance import (
    BEHAVIOUR,
    CLONE,
    DRAWN_RETURN,
    EXPLAINED_VARIANCE,
    NO_TRANSFER,
    NOTE,
    PREDATES,
    RETENTION,
    RETURN,
    SECTION,
    SIDE_KEY,
    STOCHASTIC_RETENTION,
    TEACHER,
    UNTRAINED,
    Group,
    Inheritance,
)
from mbtrpo.report.sections import notes_blocks, runs_behind


def _text(number: pd.Series | None, digits: int | None = None) -> str:
    """``mean ± std`` of one row of the numbers (the mean alone for one seed, ``–`` for none),
    with ``digits`` decimals (None: 2 below 10 in size, else 1)."""
    if number is None or number["n"] == 0:
        return "–"
    mean = float(number["mean"])
    places = digits if digits is not None else (2 if abs(mean) < 10 else 1)
    if number["n"] == 1:
        return f"{mean:.{places}f}"
    return f"{mean:.{places}f} ± {float(number['std']):.{places}f}"


class _Numbers:
    """The numbers looked up by (task, variant, policy, quantity)."""

    def __init__(self, numbers: pd.DataFrame) -> None:
        self.rows = {
            (row["task"], row["variant"], row["policy"], row["quantity"]): row
            for _, row in numbers.iterrows()
        }
        self.quantities = list(dict.fromkeys(numbers["quantity"]))

    def get(self, task: str, variant: str, policy: str, quantity: str) -> pd.Series | None:
        return self.rows.get((task, variant, policy, quantity))


def _retention_text(numbers: _Numbers, group: Group, quantity: str) -> str:
    found = numbers.get(group.task, group.name, CLONE, quantity)
    seeds = len(group.selection.seeds)
    if found is None or found["n"] == 0:
        return "– (no teacher return > 0)"
    text = _text(found, 2)
    return text if found["n"] == seeds else f"{text} ({found['n']} of {seeds} seeds)"


def _dimensions_text(numbers: _Numbers, group: Group) -> str:
    prefix = f"{EXPLAINED_VARIANCE}, dimension "
    means = [
        numbers.get(group.task, group.name, CLONE, q)
        for q in numbers.quantities
        if q.startswith(prefix)
    ]
    shown = [f"{m['mean']:.2f}" if m is not None and m["n"] else "–" for m in means]
    return f"[{', '.join(shown)}]" if shown else "–"


def _dagger_text(numbers: _Numbers, group: Group) -> str:
    parts = []
    for quantity in numbers.quantities:
        if not (quantity.startswith("DAgger iteration ") and quantity.endswith("rollout return")):
            continue
        iteration = quantity.removeprefix("DAgger iteration ").split(":")[0]
        returns = numbers.get(group.task, group.name, CLONE, quantity)
        if returns is None:
            continue
        fitted = numbers.get(
            group.task, group.name, CLONE, f"DAgger iteration {iteration}: {EXPLAINED_VARIANCE}"
        )
        parts.append(f"{iteration}: {_text(returns, 1)} (EV {_text(fitted, 2)})")
    return "; ".join(parts) or "–"


def fit_table(result: Inheritance, task: str) -> pd.DataFrame:
    """Per variant of ``task``: seeds, retention (deterministic, stochastic), explained variance
    (overall, per dimension) and, where any variant ran DAgger, its iterations."""
    numbers = _Numbers(result.numbers)
    groups = [g for g in result.groups if g.task == task]
    rows = []
    for group in groups:
        rows.append(
            {
                "variant": group.name,
                "seeds": ", ".join(str(s) for s in group.selection.seeds),
                RETENTION: _retention_text(numbers, group, RETENTION),
                STOCHASTIC_RETENTION: _retention_text(numbers, group, STOCHASTIC_RETENTION),
                EXPLAINED_VARIANCE: _text(
                    numbers.get(task, group.name, CLONE, EXPLAINED_VARIANCE), 2
                ),
                f"{EXPLAINED_VARIANCE} per dimension": _dimensions_text(numbers, group),
                "DAgger: rollout return (EV) per iteration": _dagger_text(numbers, group),
            }
        )
    table = pd.DataFrame(rows)
    if (table["DAgger: rollout return (EV) per iteration"] == "–").all():
        table = table.drop(columns="DAgger: rollout return (EV) per iteration")
    return table


def _behaviour_keys(result: Inheritance, task: str) -> list[str]:
    """The task's behaviour quantities in the order found (means first, then the sides)."""
    found = result.numbers.loc[result.numbers["task"] == task, "quantity"]
    keys = [q for q in dict.fromkeys(found) if q.startswith(BEHAVIOUR)]
    return sorted(keys, key=lambda q: q.startswith(f"{BEHAVIOUR}{SIDE_KEY}: "))


def policies_table(result: Inheritance, task: str) -> pd.DataFrame:
    """Per policy — TRPO untrained, then per variant its teacher and its clone — the return and
    the behaviour measures (mean ± std over seeds; side shares as the mean percentage)."""
    numbers = _Numbers(result.numbers)
    keys = _behaviour_keys(result, task)
    lines: list[tuple[str, str, str]] = []  # (variant, policy, seeds)
    for group in (g for g in result.groups if g.task == task):
        baseline = group.untrained
        line = (baseline.label, UNTRAINED, ", ".join(str(s) for s in baseline.seeds))
        if not baseline.empty and line not in lines:
            lines.append(line)
        seeds = ", ".join(str(s) for s in group.selection.seeds)
        lines += [(group.name, TEACHER, seeds), (group.name, CLONE, seeds)]
    rows = []
    for variant, policy, seeds in lines:
        row = {"variant": variant, "policy": policy, "seeds": seeds}
        for quantity in (RETURN, DRAWN_RETURN, *keys):
            found = numbers.get(task, variant, policy, quantity)
            if quantity.startswith(f"{BEHAVIOUR}{SIDE_KEY}: "):
                shown = f"{found['mean']:.0%}" if found is not None and found["n"] else "–"
            else:
                shown = _text(found, 1 if quantity in (RETURN, DRAWN_RETURN) else None)
            name = quantity.removeprefix(BEHAVIOUR)  # a task's key keeps the prefix if it
            row[name if name not in row else quantity] = shown  # would shadow a column
        rows.append(row)
    return pd.DataFrame(rows)


def inheritance_blocks(result: Inheritance) -> list[Block]:
    """The section: a note when nothing was measured; else per task its two tables and the
    runs behind them."""
    blocks: list[Block] = [Heading(SECTION)]
    if result.transfer_runs == 0:
        return [*blocks, Paragraph(NO_TRANSFER)]
    if not result.groups:
        return [*blocks, Paragraph(PREDATES.format(runs=result.transfer_runs))]
    blocks += [Paragraph(NOTE), *notes_blocks(result.notes)]
    for task in dict.fromkeys(g.task for g in result.groups):
        groups = [g for g in result.groups if g.task == task]
        baselines = {g.untrained.label: g.untrained for g in groups if not g.untrained.empty}
        blocks += [
            Heading(f"{SECTION} on {task}", 3),
            Table(fit_table(result, task), "Retention and fit of the clone, per variant"),
            Table(
                policies_table(result, task),
                "Teacher, clone and TRPO's untrained policy: return and behaviour",
            ),
            *runs_behind([*baselines.values(), *(g.selection for g in groups)]),
        ]
    return blocks
