"""``mbtrpo sweep FILE --only KEY=VALUE[,VALUE...]``: run a part of a sweep file.

A sweep file is sized for a whole study; ``--only`` runs the part of it that fits now, such as
one method's seed on one core and another method's seeds on the other, without writing a
second file. The runs it keeps are the file's own (the same settings, so the same run ids),
so ``--resume`` of the whole file later finds them finished.

KEY is ``task``, ``method`` or ``seed``. One KEY given twice takes the values of both
(``--only seed=4 --only seed=5`` is ``--only seed=4,5``); different KEYs must all match
(``--only method=mbtrpo --only seed=5`` is MB-TRPO's seed 5). A value that matches no run of
the file is refused, since it is a typo more often than a wish for nothing.
"""

from __future__ import annotations

import argparse
import copy
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI's parser imports this module: configuration stays unloaded
    from mbtrpo.config.experiment import ExperimentConfig
    from mbtrpo.sweep.files import Sweep

SELECTABLE = ("task", "method", "seed")
"""What ``--only`` selects on: what a sweep file's grids set for each run."""
SEED = re.compile(r"-?[0-9]+")
"""A seed as ``--only`` takes it: ASCII digits (``int()`` would take ``1_0`` and ``+4`` too)."""


def only_pair(text: str) -> tuple[str, frozenset[str]]:
    """``KEY=VALUE[,VALUE...]`` of ``--only``, checked in form (argparse's ``type``)."""
    key, equals, values = text.partition("=")
    key = key.strip()
    if not equals or key not in SELECTABLE:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not KEY=VALUE[,VALUE...] with KEY one of {', '.join(SELECTABLE)}"
        )
    chosen = frozenset(value.strip() for value in values.split(","))
    if "" in chosen:
        raise argparse.ArgumentTypeError(f"{text!r}: an empty value")
    if key == "seed":
        for value in chosen:
            if not SEED.fullmatch(value):
                raise argparse.ArgumentTypeError(f"{text!r}: seed {value!r} is not an integer")
        chosen = frozenset(str(int(value)) for value in chosen)  # "05" is seed 5
    return key, chosen


def _value(config: ExperimentConfig, key: str) -> str:
    return str(getattr(config, key))


def select_runs(sweep: Sweep, only: Sequence[tuple[str, frozenset[str]]]) -> Sweep:
    """``sweep`` with the runs ``only`` keeps, in the file's order (``sweep`` when ``only`` is
    empty); raises :class:`SweepFileError` for a value no run of the file has."""
    from mbtrpo.sweep.files import SweepFileError

    if not only:
        return sweep
    wanted: dict[str, set[str]] = {}
    for key, chosen in only:
        wanted.setdefault(key, set()).update(chosen)
    for key, values in wanted.items():
        present = {_value(config, key) for config in sweep.configs}
        missing = sorted(values - present, key=_natural)
        if missing:
            raise SweepFileError(
                f"--only {key}={','.join(missing)}: no run of sweep {sweep.name} has it "
                f"(its {key}s: {', '.join(sorted(present, key=_natural))})"
            )
    kept = [
        config
        for config in sweep.configs
        if all(_value(config, key) in values for key, values in wanted.items())
    ]
    asked = " ".join(
        f"--only {key}={','.join(sorted(values, key=_natural))}" for key, values in wanted.items()
    )
    if not kept:
        raise SweepFileError(f"{asked}: no run of sweep {sweep.name} has all of these")
    part = copy.copy(sweep)  # every other setting of the file as it is
    part.configs = kept
    part.selection = f"{len(sweep.configs)} in the file, {asked}"
    return part


def _natural(value: str) -> tuple[int, int | str]:
    """Seeds by number, names by name."""
    return (0, int(value)) if SEED.fullmatch(value) else (1, value)
