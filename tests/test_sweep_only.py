"""``mbtrpo sweep FILE --only KEY=VALUE``: a part of a sweep file, with the file's own run ids."""

import re
from pathlib import Path

import pandas as pd
import pytest

from mbtrpo.cli import main
from mbtrpo.sweep.files import load_sweep
from tests.sweep_helpers import REPO, write_sweep

FIG9_SEEDS_4_5 = str(REPO / "sweeps" / "fig9_10seeds_seeds4-5.yaml")
RUN_LINE = re.compile(r"^  (\S+/\S+/seed\d+) \((\w+)\):", re.MULTILINE)
"""A dry run's line of one run: task/method/seed and its run id."""


def _listed(capsys: pytest.CaptureFixture[str], *only: str) -> list[str]:
    """The run lines of a dry run of Figure 9's seeds 4-5 file under ``only``."""
    out = "/nonexistent-dry-run-store"  # a dry run of an absent store writes nothing
    assert main(["sweep", FIG9_SEEDS_4_5, "--out", out, "--dry-run", *only]) == 0
    return [match[0] for match in RUN_LINE.findall(capsys.readouterr().out)]


def test_only_keeps_the_runs_that_match_every_key(capsys: pytest.CaptureFixture[str]) -> None:
    assert _listed(capsys, "--only", "method=mbtrpo", "--only", "seed=5") == [
        "halfcheetah/mbtrpo/seed5"
    ]
    # One key twice: its values add up; in the file's order.
    assert _listed(capsys, "--only", "seed=5", "--only", "seed=4", "--only", "method=trpo") == [
        "halfcheetah/trpo/seed4",
        "halfcheetah/trpo/seed5",
    ]
    assert len(_listed(capsys, "--only", "task=halfcheetah")) == 6


def test_a_dry_run_of_a_part_says_so_in_its_first_line(capsys: pytest.CaptureFixture[str]) -> None:
    out = "/nonexistent-dry-run-store"
    only = ["--only", "seed=5", "--only", "method=mbtrpo,trpo", "--only", "seed=4"]
    assert main(["sweep", FIG9_SEEDS_4_5, "--out", out, "--dry-run", *only]) == 0
    assert capsys.readouterr().out.splitlines()[0] == (
        "sweep fig9_10seeds_seeds4-5: 4 runs (6 in the file, --only seed=4,5 "
        f"--only method=mbtrpo,trpo); results in {out}"
    )


def test_the_runs_kept_have_the_files_run_ids(capsys: pytest.CaptureFixture[str]) -> None:
    whole = {c.run_id() for c in load_sweep(FIG9_SEEDS_4_5).configs if c.method == "mbmf"}
    out = "/nonexistent-dry-run-store"
    assert main(["sweep", FIG9_SEEDS_4_5, "--out", out, "--dry-run", "--only", "method=mbmf"]) == 0
    assert {match[1] for match in RUN_LINE.findall(capsys.readouterr().out)} == whole


@pytest.mark.parametrize(
    ("only", "said"),
    [
        ("colour=red", "'colour=red' is not KEY=VALUE[,VALUE...] with KEY one of task, method"),
        ("method", "'method' is not KEY=VALUE"),
        ("seed=x", "seed 'x' is not an integer"),
        ("seed=1_0", "seed '1_0' is not an integer"),
        ("seed=4,", "an empty value"),
        ("method=mbtrpoo", "--only method=mbtrpoo: no run of sweep fig9_10seeds_seeds4-5 has it "
         "(its methods: mbmf, mbtrpo, trpo)"),
        ("seed=11", "(its seeds: 4, 5)"),
        ("seed=10,9", "--only seed=9,10: no run"),
    ],
)  # fmt: skip
def test_a_bad_only_is_one_line_and_exit_2_before_work(
    only: str, said: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", FIG9_SEEDS_4_5, "--out", str(out), "--only", only, "--dry-run"])
    assert exit_info.value.code == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert len(errors) == 1 and said in errors[0], errors
    assert not out.exists()


def test_keys_that_no_run_matches_together_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_sweep(
        tmp_path / "two.yaml",
        [
            {"tasks": ["pothole"], "methods": ["rs-planner"], "seeds": [0]},
            {"tasks": ["pothole"], "methods": ["trpo"], "seeds": [1]},
        ],
    )
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", str(path), "--only", "method=trpo", "--only", "seed=0", "--dry-run"])
    assert exit_info.value.code == 2
    assert "no run of sweep two has all of these" in capsys.readouterr().err


def test_a_part_run_now_is_finished_for_the_whole_file_later(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_sweep(
        tmp_path / "part.yaml", [{"tasks": ["pothole"], "methods": ["rs-planner"], "seeds": [0, 1]}]
    )
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--only", "seed=1"]) == 0
    # The first line says that this is a part of the file, and which.
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("sweep part: 1 run (2 in the file, --only seed=1), 0 already finished")
    runs = pd.read_parquet(out / "runs")
    assert list(runs["seed"]) == [1] and (runs["status"] == "ok").all()
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--dry-run", "--resume"]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("sweep part: 2 runs; results in ")  # the whole file: no note
    lines = {line.split()[0]: line for line in printed.splitlines() if "/seed" in line}
    assert lines["pothole/rs-planner/seed1"].endswith(": finished")
    assert "to run" in lines["pothole/rs-planner/seed0"]
