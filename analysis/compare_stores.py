"""Compare two result stores bit for bit, wall times aside: the same seed must give the same
curves (the renovation's check; use it after any change that must not change results).

    python analysis/compare_stores.py BEFORE_DIR AFTER_DIR

Prints, per table, the row counts and whether they are identical, and exits 1 when the curves
or episodes differ or when the run ids differ. Stored configurations may differ by settings
added since (they do not enter the run id): those keys are printed, not failed on.
"""

from __future__ import annotations

import json
import sys

import pandas as pd

KEYS = {"curves": ["run_id", "stage", "step"], "episodes": ["run_id", "stage", "episode"]}


def _table(root: str, name: str) -> pd.DataFrame:
    frame = pd.read_parquet(f"{root}/{name}").drop(columns=["wall_time_s"], errors="ignore")
    for column in ("stage", "task", "method"):
        frame[column] = frame[column].astype(str)
    return frame.sort_values(KEYS[name]).reset_index(drop=True)


def main(before: str, after: str) -> int:
    same = True
    for name in KEYS:
        x, y = _table(before, name), _table(after, name)
        identical = x.equals(y)
        same &= identical
        print(f"{name}: {len(x)} rows vs {len(y)} rows, identical: {identical}")
        if not identical and x.shape == y.shape:
            print(x.compare(y).head(20))
    x = pd.read_parquet(f"{before}/runs").sort_values("run_id")
    y = pd.read_parquet(f"{after}/runs").sort_values("run_id")
    ids = list(x["run_id"]) == list(y["run_id"])
    same &= ids
    print(f"runs: {len(x)} vs {len(y)}, run ids identical: {ids}")
    for old, new in zip(x["config"], y["config"], strict=False):
        a, b = json.loads(old), json.loads(new)
        changed = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        if changed:
            print(f"  stored configuration differs in: {', '.join(changed)}")
    return 0 if same else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print(__doc__.splitlines()[2].strip(), file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1], sys.argv[2]))
