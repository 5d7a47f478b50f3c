"""A damaged store is named file by file (exit 2), never counted; `check --repair` restores it."""

import shutil
from pathlib import Path

import pandas as pd
import pytest

from mbtrpo.cli import main
from tests.conftest import TINY_CLI_FLAGS

RUN = ["run", "--method", "rs-planner", "--epochs", "1", "--quiet", *TINY_CLI_FLAGS]
RUN += ["--set", "teacher.steps_per_epoch=420"]  # past the 400-step limit: episodes end


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("store") / "r"
    for seed in ("0", "1"):
        assert main([*RUN, "--seed", seed, "--out", str(out)]) == 0
    return out


@pytest.fixture
def store(pristine: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "r"
    shutil.copytree(pristine, copy)
    return copy


def _files(store: Path, table: str) -> list[Path]:
    return sorted((store / table).rglob("*.parquet"))


def _copy_episodes_under_another_name(store: Path) -> Path:
    first = _files(store, "episodes")[0]
    copy = first.with_name("0123456789abcdef.parquet")
    shutil.copy(first, copy)
    return copy


def _delete_curves_and_episodes(store: Path) -> Path:
    run = _files(store, "runs")[0]
    for table in ("curves", "episodes"):
        (store / table / run.relative_to(store / "runs")).unlink()
    return run


def _curves_in_place_of_runs(store: Path) -> Path:
    run = _files(store, "runs")[0]
    shutil.copy(store / "curves" / run.relative_to(store / "runs"), run)
    return run


def _truncated(store: Path) -> Path:
    path = _files(store, "curves")[0]
    path.write_bytes(path.read_bytes()[:100])
    return path


def _zero_bytes(store: Path) -> Path:
    path = _files(store, "runs")[1]
    path.write_bytes(b"")
    return path


def _bit_flipped(store: Path) -> Path:
    path = _files(store, "episodes")[1]
    import pyarrow.parquet as pq

    chunk = pq.ParquetFile(path).metadata.row_group(0).column(1)
    last_byte = chunk.data_page_offset + chunk.total_compressed_size - 1
    data = bytearray(path.read_bytes())
    data[last_byte] ^= 0x10  # the end of a data page (pages carry checksums)
    path.write_bytes(bytes(data))
    return path


def _moved_to_another_method(store: Path) -> Path:
    """A run's three files moved under another method's partition: counted there, they would
    be rows of the wrong method."""
    run = _files(store, "runs")[0]
    relative = run.relative_to(store / "runs")
    elsewhere = Path(relative.parts[0], "method=eff-planner", relative.name)
    for table in ("runs", "curves", "episodes"):
        (store / table / elsewhere).parent.mkdir(parents=True)
        (store / table / relative).rename(store / table / elsewhere)
    return store / "runs" / elsewhere


def _rows_written_twice(store: Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = _files(store, "episodes")[0]
    table = pq.read_table(path)
    pq.write_table(pa.concat_tables([table, table]), path)
    return path


def _changed_value_that_still_parses(store: Path) -> Path:
    """A value rewritten into a well-formed file: only the runs row's seal tells."""
    import pyarrow.parquet as pq

    path = _files(store, "curves")[0]
    table = pq.read_table(path)
    index = table.column_names.index("reward")
    pq.write_table(table.set_column(index, "reward", [[1e9] * table.num_rows]), path)
    return path


DAMAGES = {
    "copy under another name": _copy_episodes_under_another_name,
    "curves and episodes deleted": _delete_curves_and_episodes,
    "curves file as a runs file": _curves_in_place_of_runs,
    "truncated": _truncated,
    "zero bytes": _zero_bytes,
    "bit flipped": _bit_flipped,
    "moved to another method": _moved_to_another_method,
    "rows written twice": _rows_written_twice,
    "a value changed": _changed_value_that_still_parses,
}


@pytest.mark.parametrize("compacted", [False, True], ids=["files", "compacted"])
@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_store_is_named_and_refused_then_repaired(
    damage: str, compacted: bool, store: Path, capsys
) -> None:
    # Compacted: the damage is made after `mbtrpo compact`, whose tables hold the rows as they
    # were; the readers must find it all the same (a changed file is read, never trusted).
    if compacted:
        assert main(["compact", str(store)]) == 0
    damaged = DAMAGES[damage](store)
    capsys.readouterr()
    for argv in (["summary", str(store)], [*RUN, "--seed", "0", "--out", str(store)]):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(damaged) in err[0], err

    assert main(["check", str(store)]) == 1
    assert str(damaged) in capsys.readouterr().out
    assert main(["check", str(store), "--repair"]) == 0
    assert "sound" in capsys.readouterr().out
    assert not damaged.exists()
    assert any((store / "_quarantine").rglob(damaged.name))  # moved aside, not deleted
    assert main(["summary", str(store)]) == 0
    # The store is usable again: a run whose files were moved aside runs again.
    assert main([*RUN, "--seed", "0", "--out", str(store)]) == 0
    assert main([*RUN, "--seed", "1", "--out", str(store)]) == 0
    runs = pd.read_parquet(store / "runs")
    assert sorted(runs["seed"]) == [0, 1] and (runs["status"] == "ok").all()


def test_leftovers_of_an_interrupted_run_are_listed_but_do_not_block(store: Path, capsys) -> None:
    run = _files(store, "runs")[0]
    run.unlink()  # as if killed between the curves and the runs writes
    temporary = run.parent / f".{run.name}.abc.tmp"
    temporary.write_bytes(b"partial")
    # Stray files no reader reads (they read `*.parquet`, skipping hidden ones).
    strays = [store / "curves" / ".DS_Store", store / "curves" / "notes.txt"]
    strays.append(_files(store, "episodes")[0].with_suffix(".parquet.bak"))
    for stray in strays:
        stray.write_text("not a table\n")
    assert main(["summary", str(store)]) == 0
    assert "| 1 |" in capsys.readouterr().out  # one finished run counted
    assert main(["check", str(store)]) == 0
    out = capsys.readouterr().out
    assert "leftover" in out and "no runs row" in out and str(temporary) in out
    assert all(f"leftover: {stray}: a stray file" in out for stray in strays), out
    assert "\ndamaged: " not in f"\n{out}"
    assert main(["check", str(store), "--repair"]) == 0
    assert not temporary.exists() and not any(stray.exists() for stray in strays)
    assert main(["check", str(store)]) == 0 and "sound" in capsys.readouterr().out


def test_check_of_a_sound_store_and_of_no_store(store: Path, tmp_path: Path, capsys) -> None:
    assert main(["check", str(store)]) == 0
    assert "sound" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main(["check", str(tmp_path / "nothing")])
    assert exit_info.value.code == 2


@pytest.mark.parametrize(
    "shipped", ["data/readings", "data/readings-10", "data/fig8-10", "data/cheetah-fig9"]
)
def test_the_verified_read_gives_the_readers_frames_from_one_read(shipped: str) -> None:
    """summary and report read each file once: the check's bytes, kept (not read again)."""
    from mbtrpo.results.check import read_verified
    from mbtrpo.results.store import ResultStore

    root = Path(__file__).resolve().parent.parent / shipped
    verified = read_verified(root)
    for table, frame in verified.items():
        assert len(frame) > 0
        pd.testing.assert_frame_equal(frame, ResultStore(root).read(table))


def test_the_verified_read_refuses_a_damaged_store(store: Path) -> None:
    from mbtrpo.results.check import read_verified
    from mbtrpo.results.store import ResultsError

    (file,) = list((store / "curves").rglob("*.parquet"))[:1]
    file.write_bytes(file.read_bytes()[:-20])
    with pytest.raises(ResultsError, match=r"damaged results: .*unreadable Parquet"):
        read_verified(store)


def test_a_quarantine_that_cannot_be_made_is_one_line_and_moves_nothing(
    store: Path, capsys
) -> None:
    _truncated(store)
    quarantine = store / "_quarantine"
    quarantine.write_text("x")  # a file where the quarantine's folder goes
    before = sorted(str(p) for p in store.rglob("*"))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["check", str(store), "--repair"])
    assert exit_info.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"mbtrpo: error: {quarantine}: the quarantine cannot be made (")
    assert line.endswith("); nothing was moved")
    assert sorted(str(p) for p in store.rglob("*")) == before
