"""analysis/fig9_transfer_cost.py on the shipped store: what each teacher and variant cost."""

import json
import re
from pathlib import Path

import pandas as pd
import pytest

from tests.sweep_helpers import REPO

STORE = REPO / "data" / "cheetah-fig9-transfer"


def _cpu_seconds() -> pd.DataFrame:
    """One row per transfer run of the store: method, labels, DAgger iterations, seed, CPU-s."""
    from mbtrpo.report.load import load

    rows = []
    for _, run in load(STORE).runs.iterrows():
        config = json.loads(run["config"])
        if config["method"] in ("mbtrpo", "mbmf"):
            transfer = config["transfer"]
            rows.append(
                {
                    "method": config["method"],
                    "labels": transfer["labels"],
                    "dagger": transfer["dagger_iterations"],
                    "statistics": transfer.get("observation_statistics", "teacher"),
                    "seed": int(run["seed"]),
                    "cpu": float(run["cpu_time_s"]),
                }
            )
    return pd.DataFrame(rows)


@pytest.mark.skipif(not STORE.is_dir(), reason="the shipped store is not in this checkout")
def test_the_cost_table_prices_each_teacher_as_its_bc_run_less_its_top_k_run(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from analysis.fig9_transfer_cost import main

    assert main([str(STORE), "--seeds", "10", "--cores", "2"]) == 0
    printed = capsys.readouterr().out
    runs = _cpu_seconds()
    paper = runs[(runs["statistics"] == "teacher")]
    for method in ("mbtrpo", "mbmf"):
        mine = paper[paper["method"] == method]
        bc = mine[(mine["labels"] == "executed") & (mine["dagger"] == 0)].set_index("seed")["cpu"]
        top_k = mine[(mine["labels"] == "top-k") & (mine["dagger"] == 0)].set_index("seed")["cpu"]
        teacher = (bc - top_k).dropna()
        line = next(x for x in printed.splitlines() if x.startswith(f"| the {method} teacher"))
        assert f"| {len(teacher)} | {teacher.mean():,.0f} " in line
    # Every variant's mean enters the per-seed total once, TRPO from scratch among them.
    rows = re.findall(r"^\| [^|]+ \| \d+ \| ([\d,]+) \(", printed, flags=re.M)
    means = [float(m.replace(",", "")) for m in rows]  # every row, the teachers alone last
    variant_means = means[: len(means) - 2]  # the two "teacher alone" rows are not runs
    per_seed = re.search(r"\(([\d.]+) per seed\)", printed)
    assert per_seed is not None
    assert float(per_seed.group(1)) == pytest.approx(sum(variant_means) / 3600, abs=0.006)


def test_the_cost_table_refuses_bad_input_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from analysis.fig9_transfer_cost import main

    for argv in ([str(tmp_path / "absent")], [str(tmp_path)], [str(STORE), "--cores", "0"]):
        assert main(argv) == 2, argv
        error = capsys.readouterr().err
        assert len(error.strip().splitlines()) == 1 and "Traceback" not in error, argv
