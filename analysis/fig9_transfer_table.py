"""The README's per-variant table of Figure 9 at the paper's transfer budget, from a store.

    python analysis/fig9_transfer_table.py [STORE]   # default data/cheetah-fig9-transfer

Per variant (as ``mbtrpo report`` names them): the seeds, the clone's deterministic retention
and the fit's explained variance (mean over seeds, the report's "What the clone inherited"),
the jumpstart (first evaluation return) and the final evaluation return (mean over seeds, and
each seed's in brackets), and the learners per gait at the last evaluation (the report's "How
the learners end"). TRPO from scratch is one line. Prints Markdown.
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np

from mbtrpo.report.gaits import gait_groups
from mbtrpo.report.inheritance import CLONE, EXPLAINED_VARIANCE, RETENTION, inheritance
from mbtrpo.report.load import ReportData, load
from mbtrpo.results.records import Stage

ORDER = (
    ("mbtrpo", "MB-TRPO, the paper's BC"),
    ("mbtrpo (DAgger 3×2, weight decay 0.001)", "MB-TRPO, DAgger as Nagabandi"),
    ("mbtrpo (labels top-k)", "MB-TRPO, top-k labels"),
    ("mbtrpo (DAgger 3×2, labels top-k, weight decay 0.001)", "MB-TRPO, top-k + DAgger"),
    ("mbtrpo (fresh statistics)", "MB-TRPO, BC, fresh statistics"),
    ("mbtrpo (labels top-k, fresh statistics)", "MB-TRPO, top-k, fresh statistics"),
    ("mbmf", "MB-MF, the paper's BC"),
    ("mbmf (DAgger 3×2, weight decay 0.001)", "MB-MF, DAgger as Nagabandi"),
    ("mbmf (labels top-k)", "MB-MF, top-k labels"),
    ("mbmf (DAgger 3×2, labels top-k, weight decay 0.001)", "MB-MF, top-k + DAgger"),
    ("mbmf (fresh statistics)", "MB-MF, BC, fresh statistics"),
    ("mbmf (labels top-k, fresh statistics)", "MB-MF, top-k, fresh statistics"),
    ("trpo", "TRPO from scratch"),
)


def _first_and_final(data: ReportData, run_ids: list[str]) -> tuple[list[float], list[float]]:
    curves = data.curves[
        (data.curves["stage"] == Stage.LEARNER) & data.curves["run_id"].isin(run_ids)
    ]
    curves = curves.sort_values("learner_samples")
    by_run = curves.groupby("run_id")["eval_return_mean"]
    first, final = by_run.first(), by_run.last()
    return [float(first[r]) for r in run_ids], [float(final[r]) for r in run_ids]


def main(argv: list[str]) -> int:
    store = Path(argv[0]) if argv else Path("data/cheetah-fig9-transfer")
    data = load(store)
    numbers = inheritance(data).numbers
    gaits = {(g.selection.task, g.selection.label): g for g in gait_groups(data)}
    columns = ("variant", "seeds", "retention", "explained variance", "jumpstart")
    print(f"| {' | '.join(columns)} | final return | the learners end |")
    print("|---|---|---|---|---|---|---|")
    named = dict(ORDER)
    others = sorted(label for task, label in gaits if task == "halfcheetah" and label not in named)
    for label, words in [*ORDER, *((label, label) for label in others)]:  # none left out
        group = gaits.get(("halfcheetah", label))
        if group is None:
            continue
        selection = group.selection
        first, final = _first_and_final(data, selection.run_ids)

        def mean_of(quantity: str, label: str = label) -> str:
            row = numbers[(numbers["variant"] == label) & (numbers["policy"] == CLONE)]
            row = row[row["quantity"] == quantity]
            return "–" if row.empty or not row["n"].iloc[0] else f"{row['mean'].iloc[0]:.2f}"

        counts = Counter(run.gait for run in group.runs)
        ends = ", ".join(f"{gait} {n}" for gait, n in counts.most_common()) or "not measured"
        each = (
            ", ".join(f"{v:.1f}" for v in final)
            if len(final) <= 5
            else f"{min(final):.1f}–{max(final):.1f}"
        )
        print(
            f"| {words} | {len(selection.seeds)} | {mean_of(RETENTION)} | "
            f"{mean_of(EXPLAINED_VARIANCE)} | {np.mean(first):.1f} | "
            f"{np.mean(final):.1f} ({each}) | {ends} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
