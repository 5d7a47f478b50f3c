"""analysis/ship_store.py --also: another store's runs of some methods join the shipped copy."""

from pathlib import Path

import pytest

from analysis.ship_store import main as ship_main
from mbtrpo.cli import main
from mbtrpo.results.store import ResultStore
from tests.test_report import _learner, _run_row, _teacher


def _store(root: Path, runs: list[tuple[str, int]]) -> dict[str, str]:
    """A store of ``(method, seed)`` runs written through the real store; run id -> method."""
    store = ResultStore.open(root)
    ids = {}
    for method, seed in runs:
        row = _run_row(method, seed)
        tables = (
            _learner(method, seed, [0.0, 10.0])
            if method == "trpo"
            else _teacher(method, seed, 100.0, 1)
        )
        store.write_run(row, *tables)
        ids[row["run_id"]] = method
    return ids


def test_also_adds_the_runs_of_the_named_methods_only(tmp_path: Path, capsys) -> None:
    learners = _store(tmp_path / "new", [("trpo", 0), ("trpo", 1)])
    older = _store(tmp_path / "old", [("rs-planner", 0), ("eff-planner", 0), ("trpo", 2)])
    shipped = tmp_path / "shipped"
    also = f"{tmp_path / 'old'}:rs-planner,eff-planner"
    assert ship_main([str(tmp_path / "new"), str(shipped), "--also", also]) == 0
    assert "4 runs shipped" in capsys.readouterr().out
    expected = learners | {i: m for i, m in older.items() if m != "trpo"}
    store = ResultStore(shipped)
    assert dict(zip(*(store.read("runs")[c] for c in ("run_id", "method")), strict=True)) == (
        expected
    )
    for table in ("curves", "episodes"):  # each run's rows came along, and no others
        assert set(store.read(table)["run_id"]) == set(expected), table
    assert main(["check", str(shipped)]) == 0


@pytest.mark.parametrize(
    ("also", "said"),
    [
        ("{old}:mbtrpo", "no finished run of mbtrpo"),
        ("{old}", "expected STORE:METHOD"),
        ("{tmp}/nowhere:trpo", "not a result store"),
    ],
)
def test_a_bad_also_is_refused_before_anything_is_written(
    also: str, said: str, tmp_path: Path, capsys
) -> None:
    _store(tmp_path / "new", [("trpo", 0)])
    _store(tmp_path / "old", [("rs-planner", 0)])
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / "kept").write_text("the earlier copy")
    also = also.format(old=tmp_path / "old", tmp=tmp_path)
    argv = [str(tmp_path / "new"), str(shipped), "--also", also]
    if "expected" in said:  # argparse's own one-line error
        with pytest.raises(SystemExit) as exited:
            ship_main(argv)
        assert exited.value.code == 2
    else:
        assert ship_main(argv) == 2
    assert said in capsys.readouterr().err
    assert (shipped / "kept").read_text() == "the earlier copy"
