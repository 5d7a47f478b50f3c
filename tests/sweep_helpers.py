"""Writing small sweep files and reading back what sweeps wrote."""

from pathlib import Path
from typing import Any

import pandas as pd
import yaml

REPO = Path(__file__).resolve().parent.parent

TINY_BASE: dict[str, Any] = yaml.safe_load((REPO / "sweeps" / "smoke.yaml").read_text())["base"]


def write_sweep(path: Path, grids: list[dict[str, Any]], **extra: Any) -> Path:
    """A sweep file with smoke.yaml's tiny settings and the given grids."""
    spec = {"name": path.stem, "base": TINY_BASE, "grids": grids, **extra}
    path.write_text(yaml.safe_dump(spec))
    return path


def table_counts(out: Path) -> dict[str, pd.Series]:
    """Rows per run id in each table (duplicates show up as counts above one)."""
    counts = {}
    for table in ("runs", "curves", "episodes"):
        frame = pd.read_parquet(out / table) if (out / table).exists() else pd.DataFrame()
        counts[table] = frame.groupby("run_id").size() if len(frame) else pd.Series(dtype=int)
    return counts
