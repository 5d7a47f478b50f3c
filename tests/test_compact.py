"""`mbtrpo compact`: a store's compacted tables read as its files do, and are never trusted for
a file that has changed since; a damaged or stale compact is named and set aside, not used.

The damage cases of `mbtrpo check` on a compacted store are in tests/test_store_check.py (each
damage made after `mbtrpo compact`) and tests/test_store_damage.py (every 31st byte flipped)."""

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from mbtrpo.cli import main
from mbtrpo.results import check as checking
from mbtrpo.results.check import read_verified
from mbtrpo.results.compact import COMPACT, INDEX
from mbtrpo.results.store import ResultStore
from tests import test_store_check
from tests.test_store_check import RUN, _files

pristine = test_store_check.pristine  # two tiny runs, made once for the module


@pytest.fixture
def store(pristine: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "r"
    shutil.copytree(pristine, copy)
    return copy


def _reads(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The table files the check reads from here on (their paths below the store's tables)."""
    read: list[str] = []
    original = checking._content

    def counted(file, keep=False):  # type: ignore[no-untyped-def]
        read.append(f"{file.table}/{file.run_id}")
        return original(file, keep)

    monkeypatch.setattr(checking, "_content", counted)
    return read


def _same_frames(left: dict[str, pd.DataFrame], right: dict[str, pd.DataFrame]) -> None:
    for table in ("runs", "curves", "episodes"):
        pd.testing.assert_frame_equal(left[table], right[table])


def _uncompacted(store: Path, tmp_path: Path) -> dict[str, pd.DataFrame]:
    """The store read from its files alone (a copy without its compact)."""
    copy = tmp_path / "without-compact"
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(store, copy, ignore=shutil.ignore_patterns(COMPACT))
    frames = read_verified(copy)
    for frame in frames.values():  # the partition columns name the same runs in either copy
        assert len(frame) > 0
    return frames


def test_a_compacted_store_reads_as_its_files_without_opening_them(
    store: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    orphan = _files(store, "runs")[0]
    shutil.copy(orphan, tmp_path / "runs-row")
    orphan.unlink()  # an interrupted run's curves and episodes: leftovers, read as ever
    assert main(["compact", str(store)]) == 0
    out = capsys.readouterr().out
    assert f"{store / COMPACT}: 5 files of 1 runs compacted" in out, out
    expected = _uncompacted(store, tmp_path)
    read = _reads(monkeypatch)
    _same_frames(read_verified(store), expected)
    assert read == []  # every row came from the compact
    for table, frame in read_verified(store).items():
        pd.testing.assert_frame_equal(frame, ResultStore(store).read(table))
    assert main(["check", str(store)]) == 0  # the orphan's two leftovers, no word on the compact
    assert str(store / COMPACT) not in capsys.readouterr().out


def test_files_new_rewritten_or_gone_since_are_read_from_the_store(
    store: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    assert main(["compact", str(store)]) == 0
    assert main([*RUN, "--seed", "2", "--out", str(store)]) == 0  # new files
    assert main([*RUN, "--seed", "0", "--force", "--out", str(store)]) == 0  # rewritten
    gone = _files(store, "runs")
    config = [pd.read_parquet(path)["seed"].item() for path in gone]
    for path in [gone[config.index(1)]]:  # run seed 1 moved aside: its rows must not be read
        for table in ("runs", "curves", "episodes"):
            (store / table / path.relative_to(store / "runs")).unlink()
    capsys.readouterr()
    read = _reads(monkeypatch)
    frames = read_verified(store)
    assert sorted(frames["runs"]["seed"]) == [0, 2]
    assert len(read) == 6  # the three files of each run written since, and no other
    monkeypatch.undo()
    _same_frames(frames, _uncompacted(store, tmp_path))
    assert main(["check", str(store)]) == 0
    out = capsys.readouterr().out
    assert f"leftover: {store / COMPACT}: a stale compact: 6 of the files it covers" in out, out
    assert main(["compact", str(store)]) == 0  # written again: the check says sound
    assert main(["check", str(store)]) == 0 and "sound" in capsys.readouterr().out


def _flip_a_table_byte(folder: Path) -> None:
    table = next(folder.glob("curves-*.parquet"))
    data = bytearray(table.read_bytes())
    data[len(data) // 2] ^= 0x01
    table.write_bytes(bytes(data))


def _garbage_index(folder: Path) -> None:
    (folder / INDEX).write_text('{"format": "mbtrpo-compact", "version": 1, "files": [')


def _foreign_index(folder: Path) -> None:
    index = json.loads((folder / INDEX).read_text())
    (folder / INDEX).write_text(json.dumps(index | {"version": 99}))


def _table_elsewhere(folder: Path) -> None:
    index = json.loads((folder / INDEX).read_text())
    index["tables"]["runs"]["file"] = "../../runs/x.parquet"
    (folder / INDEX).write_text(json.dumps(index))


def _table_deleted(folder: Path) -> None:
    next(folder.glob("episodes-*.parquet")).unlink()


COMPACT_DAMAGES = {
    "a byte of a table flipped": (_flip_a_table_byte, "is not as written"),
    "index cut short": (_garbage_index, "unreadable"),
    "index of another version": (_foreign_index, "not of format mbtrpo-compact version 1"),
    "a table named outside the compact": (_table_elsewhere, "names '../../runs/x.parquet'"),
    "a table deleted": (_table_deleted, "unreadable"),
}


@pytest.mark.parametrize("damage", list(COMPACT_DAMAGES))
def test_a_damaged_compact_is_named_not_used_and_moved_aside(
    damage: str, store: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    assert main(["compact", str(store)]) == 0
    expected = _uncompacted(store, tmp_path)
    harm, said = COMPACT_DAMAGES[damage]
    harm(store / COMPACT)
    capsys.readouterr()
    read = _reads(monkeypatch)
    _same_frames(read_verified(store), expected)
    assert len(read) == 6  # every file read, none taken from the damaged compact
    (warning,) = capsys.readouterr().err.strip().splitlines()
    assert warning.startswith(f"warning: {store / COMPACT}: ") and said in warning, warning
    monkeypatch.undo()
    assert main(["check", str(store)]) == 0
    out = capsys.readouterr().out
    assert f"leftover: {store / COMPACT}: a damaged compact" in out and said in out, out
    assert main(["check", str(store), "--repair"]) == 0
    assert not (store / COMPACT).exists() and any((store / "_quarantine").rglob(INDEX))
    assert main(["summary", str(store)]) == 0
    assert capsys.readouterr().err == ""


def test_compact_refuses_a_damaged_store_and_writes_nothing(store: Path, capsys) -> None:
    curves = _files(store, "curves")[0]
    curves.write_bytes(curves.read_bytes()[:-20])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["compact", str(store)])
    assert exit_info.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()[1:]  # after "reading and checking"
    assert str(curves) in line and "unreadable Parquet" in line, line
    assert not (store / COMPACT).exists()


def test_compact_of_no_store_is_one_line(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["compact", str(tmp_path / "nothing")])
    assert exit_info.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "nothing").exists()


def test_compacting_again_replaces_the_old_tables(store: Path) -> None:
    assert main(["compact", str(store)]) == 0
    first = sorted(p.name for p in (store / COMPACT).iterdir())
    assert main([*RUN, "--seed", "2", "--out", str(store)]) == 0
    assert main(["compact", str(store)]) == 0
    second = sorted(p.name for p in (store / COMPACT).iterdir())
    assert len(second) == 4 and INDEX in second  # three tables and the index, no old ones
    assert set(first) & set(second) == {INDEX}


def test_a_large_store_read_file_by_file_suggests_compact(store: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(checking, "COMPACT_HINT", 6)  # the store's six files count as large
    assert main(["summary", str(store)]) == 0
    (note,) = capsys.readouterr().err.strip().splitlines()
    assert note.startswith(f"note: 6 files of {store} read one by one; `mbtrpo compact {store}`")
    assert main(["compact", str(store)]) == 0
    capsys.readouterr()
    assert main(["summary", str(store)]) == 0
    assert capsys.readouterr().err == ""  # read from the compact
