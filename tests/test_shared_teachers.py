"""Teachers shared between runs (mbtrpo.run.teachers): a run whose teacher an earlier run made takes
it from the store, runs no teacher epoch, and ends with the rows and the policy it would have
made alone; `mbtrpo check` covers the shared teachers; a sweep trains each teacher once."""

from __future__ import annotations

import io
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import torch

from mbtrpo.cli import main
from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.results.check import check_store, verify_store
from mbtrpo.results.saved_files import TEACHER_FORMAT as FORMAT
from mbtrpo.results.saved_files import UnfitFile, read_teacher
from mbtrpo.results.storage import Location, ResultsError
from mbtrpo.results.store import ResultStore
from mbtrpo.run.pipeline import run_experiment
from mbtrpo.run.progress import Progress
from mbtrpo.run.teachers import shared_teacher_id, teacher_file, teacher_id
from mbtrpo.sweep.files import load_sweep
from mbtrpo.sweep.teacher_order import order_by_teacher
from tests.conftest import TINY, tiny_config
from tests.sweep_helpers import run_sweep_cli

SMALL: dict[str, Any] = {
    "teacher.steps_per_epoch": 64,
    "teacher.pretrain_samples": 200,
    "dynamics.pretrain_epochs": 2,
    "learner.timesteps": 256,
    "learner.n_steps": 128,
    "learner.eval_every": 128,
}
"""TINY made smaller still: each run a few seconds."""

OTHER_TRANSFER: dict[str, Any] = {"transfer.samples": 100, "transfer.log_std": -0.5}


def _config(**overrides: Any) -> ExperimentConfig:
    return tiny_config(**{**SMALL, **overrides})


class _Counted:
    """A run's progress: its notice lines and the teacher epochs it ran."""

    def __init__(self) -> None:
        self.notices: list[str] = []
        self.epochs = 0

    def progress(self) -> Progress:
        def epoch(_: object) -> None:
            self.epochs += 1

        return Progress(on_epoch=epoch, on_notice=self.notices.append)


def _run(config: ExperimentConfig, root: Path) -> _Counted:
    counted = _Counted()
    result = run_experiment(config, ResultStore.open(root), counted.progress())
    assert result.status == "ok", result.error
    return counted


def _rows(root: Path, config: ExperimentConfig, table: str) -> pd.DataFrame:
    key = (config.task, config.method, config.run_id())
    return ResultStore(root).read_run(table, *key)


def _policy(root: Path, config: ExperimentConfig) -> dict[str, torch.Tensor]:
    folder = root / "artifacts" / f"task={config.task}" / f"method={config.method}"
    state: dict[str, torch.Tensor] = torch.load(
        folder / config.run_id() / "trpo_policy.pt", weights_only=True
    )["state_dict"]
    return state


def _shared_file(root: Path, config: ExperimentConfig) -> Path:
    shared_id = teacher_id(config)
    assert shared_id is not None
    return teacher_file(Location.of(root), config.task, shared_id).path


@pytest.fixture(scope="module")
def scratch_b(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Run B (other transfer settings) made from scratch, alone in its store."""
    root = tmp_path_factory.mktemp("scratch")
    counted = _run(_config(method="mbtrpo", **OTHER_TRANSFER), root)
    assert counted.epochs == 2 and counted.notices == []
    return root


def test_a_run_takes_an_earlier_runs_teacher_and_ends_as_if_it_had_made_it(
    tmp_path: Path, scratch_b: Path
) -> None:
    a = _config(method="mbtrpo")
    b = _config(method="mbtrpo", **OTHER_TRANSFER)
    assert a.run_id() != b.run_id() and teacher_id(a) == teacher_id(b)
    made = _run(a, tmp_path)
    assert made.epochs == 2 and made.notices == []
    assert _shared_file(tmp_path, a).is_file()

    took = _run(b, tmp_path)
    assert took.epochs == 0  # no teacher epoch ran
    assert took.notices == [
        f"its teacher is shared in the store (teacher {teacher_id(b)}): no teacher epoch runs"
    ]
    for table in ("curves", "episodes"):
        shared = _rows(tmp_path, b, table).drop(columns="wall_time_s", errors="ignore")
        alone = _rows(scratch_b, b, table).drop(columns="wall_time_s", errors="ignore")
        assert len(shared) > 0
        pd.testing.assert_frame_equal(shared, alone)
    # The restored epochs carry the wall times they were made in: A's.
    teacher = {
        name: _rows(tmp_path, config, "curves").query("stage == 'teacher'")["wall_time_s"]
        for name, config in (("a", a), ("b", b))
    }
    assert teacher["a"].tolist() == teacher["b"].tolist()
    first, second = _policy(tmp_path, b), _policy(scratch_b, b)
    assert first.keys() == second.keys()
    assert all(torch.equal(first[name], second[name]) for name in first)
    # Its own checkpoints are gone, the shared teacher stays, the store is sound.
    assert not (tmp_path / "checkpoints").exists()
    assert _shared_file(tmp_path, a).is_file()
    assert check_store(tmp_path) == []


class _Stop(BaseException):
    """Stands for a kill right after a learner checkpoint was written."""


def test_a_run_on_a_shared_teacher_stopped_in_its_learner_continues_there(
    tmp_path: Path, scratch_b: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mbtrpo.run.checkpoints import RunCheckpoints

    _run(_config(method="mbtrpo"), tmp_path)
    b = _config(method="mbtrpo", **OTHER_TRANSFER, **{"checkpoints.learner_updates": 1})
    original = RunCheckpoints.saver

    def stopping_saver(self: RunCheckpoints, stage: str) -> Any:
        save = original(self, stage)

        def stop_after(state: Any) -> None:
            save(state)
            if stage == "learner":
                raise _Stop

        return stop_after

    with monkeypatch.context() as patch:
        patch.setattr(RunCheckpoints, "saver", stopping_saver)
        with pytest.raises(_Stop):
            run_experiment(b, ResultStore.open(tmp_path))
    took = _run(b, tmp_path)
    assert took.epochs == 0
    (line,) = took.notices
    assert line.startswith("continuing from its checkpoint at learner step 128; its teacher is")
    for table in ("curves", "episodes"):
        shared = _rows(tmp_path, b, table).drop(columns="wall_time_s", errors="ignore")
        alone = _rows(scratch_b, b, table).drop(columns="wall_time_s", errors="ignore")
        pd.testing.assert_frame_equal(shared, alone)
    first, second = _policy(tmp_path, b), _policy(scratch_b, b)
    assert all(torch.equal(first[name], second[name]) for name in first)


def test_the_teacher_id_is_what_the_teacher_computes_from() -> None:
    base = _config(method="mbtrpo")
    same = [
        _config(method="eff-planner"),
        _config(method="mbtrpo", **OTHER_TRANSFER),
        _config(method="mbtrpo", **{"learner.timesteps": 512, "learner.gamma": 0.9}),
        _config(method="mbtrpo", experiment="other", threads=2, device="cpu", artifacts=False),
        _config(method="mbtrpo", **{"checkpoints.teacher_epochs": 3}),
    ]
    assert {teacher_id(config) for config in same} == {teacher_id(base)}
    other = [
        _config(method="mbmf"),
        _config(method="mbtrpo", seed=1),
        _config(method="mbtrpo", **{"teacher.epochs": 3}),
        _config(method="mbtrpo", **{"dynamics.finetune_epochs": 3}),
        _config(method="mbtrpo", **{"effective_action.max_replans": 5}),
        _config(method="mbtrpo", task_options={"layout": "wall"}),
    ]
    ids = [teacher_id(config) for config in other]
    assert teacher_id(base) not in ids and len(set(ids)) == len(ids)
    # random_shooting constants are not the effective-action teacher's, and the other way round.
    assert teacher_id(_config(method="mbtrpo", **{"random_shooting.num_sequences": 7})) == (
        teacher_id(base)
    )
    assert teacher_id(_config(method="mbmf", **{"random_shooting.num_sequences": 7})) != (
        teacher_id(_config(method="mbmf"))
    )
    assert teacher_id(_config(method="trpo")) is None
    assert shared_teacher_id(_config(method="mbtrpo", **{"checkpoints.enabled": False})) is None
    assert shared_teacher_id(_config(method="eff-planner", **{"teacher.epochs": 0})) is None


def test_a_planner_and_its_transfer_method_share_a_teacher(tmp_path: Path) -> None:
    planner, transfer = _config(method="rs-planner"), _config(method="mbmf")
    assert teacher_id(planner) == teacher_id(transfer) != teacher_id(_config(method="mbtrpo"))
    assert _run(planner, tmp_path).epochs == 2
    took = _run(transfer, tmp_path)
    assert took.epochs == 0 and "its teacher is shared in the store" in took.notices[0]
    # The planner-only run's rows are the transfer run's teacher rows.
    for table in ("curves", "episodes"):
        rows = [
            _rows(tmp_path, config, table)
            .query("stage in ('pretrain', 'teacher')")
            .drop(columns="run_id")
            for config in (planner, transfer)
        ]
        pd.testing.assert_frame_equal(  # (the learner's rows make the transfer's floats)
            rows[0].reset_index(drop=True), rows[1].reset_index(drop=True), check_dtype=False
        )
    # And the other way round: a transfer run's teacher serves a planner-only run.
    eff, mbtrpo = _config(method="eff-planner", seed=1), _config(method="mbtrpo", seed=1)
    assert _run(mbtrpo, tmp_path / "second").epochs == 2
    assert _run(eff, tmp_path / "second").epochs == 0
    assert len(list((tmp_path / "second" / "teachers").rglob("teacher.pt"))) == 1


def _rewrite(file: Path, change: Any) -> None:
    saved = torch.load(file, weights_only=True)
    change(saved)
    buffer = io.BytesIO()
    torch.save(saved, buffer)
    file.write_bytes(buffer.getvalue())


@pytest.mark.parametrize(
    ("damage", "named", "said"),
    [
        (lambda f: f.write_bytes(f.read_bytes()[:1000]), "is unreadable", "is unreadable"),
        (lambda f: _rewrite(f, lambda s: s.update(format="x")), "is not an mbtrpo", "is not"),
        (
            lambda f: _rewrite(f, lambda s: s.update(teacher_id="0" * 16)),
            "holds teacher '0000000000000000', not its folder's",
            "holds teacher",
        ),
        (  # sound, but another code's: not damage, and not used either
            lambda f: _rewrite(f, lambda s: s.update(source="0" * 64)),
            None,
            "was written by other code or package versions (source 00000000",
        ),
    ],
    ids=["truncated", "foreign", "another-id", "other-code"],
)
def test_a_damaged_or_foreign_teacher_is_named_by_check_and_not_used(
    tmp_path: Path, damage: Any, named: str | None, said: str
) -> None:
    a = _config(method="eff-planner")
    _run(a, tmp_path)
    file = _shared_file(tmp_path, a)
    damage(file)
    problems = check_store(tmp_path)
    if named is None:
        assert problems == []
    else:
        (problem,) = problems
        assert problem.damage and problem.path.path == file and named in problem.line()
        verify_store(tmp_path)  # the check before a read looks at places only: files unread
    took = _run(_config(method="mbtrpo"), tmp_path)
    assert took.epochs == 2  # it made its own teacher
    assert len(took.notices) == 1 and said in took.notices[0], took.notices
    assert took.notices[0].startswith(f"shared teacher {file} ")
    # ... and shared it in place of the one this code could not use.
    assert read_teacher(Location.of(file))["format"] == FORMAT
    assert check_store(tmp_path) == []


def test_check_names_what_is_out_of_place_under_teachers_and_repair_moves_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _config(method="eff-planner")
    _run(a, tmp_path)
    file = _shared_file(tmp_path, a)
    teachers = tmp_path / "teachers"
    (teachers / "notes.txt").write_text("mine")
    (teachers / "task=pothole" / "not-an-id").mkdir()
    (file.parent / "extra.pt").write_bytes(b"")
    (file.parent / f".{file.name}.0.tmp").write_bytes(b"half")  # an unfinished write
    folder_in_place = teachers / "task=pothole" / ("0" * 16) / "teacher.pt"
    folder_in_place.mkdir(parents=True)
    found = {problem.path.path: problem for problem in check_store(tmp_path)}
    assert set(found) == {
        teachers / "notes.txt",
        teachers / "task=pothole" / "not-an-id",
        file.parent / "extra.pt",
        file.parent / f".{file.name}.0.tmp",
        folder_in_place,
    }
    assert not found[file.parent / f".{file.name}.0.tmp"].damage
    assert "a shared teacher that is not a file" in found[folder_in_place].line()
    assert all(p.damage for path, p in found.items() if not path.name.endswith(".tmp"))
    assert main(["check", str(tmp_path)]) == 1
    with pytest.raises(ResultsError, match=r"notes\.txt: not a shared teacher"):
        verify_store(tmp_path)  # layout damage is refused before a read, as any damage
    capsys.readouterr()
    assert main(["check", str(tmp_path), "--repair"]) == 0
    assert "sound" in capsys.readouterr().out
    assert file.is_file() and check_store(tmp_path) == []
    # The finished run is whole: moving a teacher aside takes no run's files with it.
    assert ResultStore(tmp_path).is_finished(a.task, a.method, a.run_id())


def test_a_folder_in_a_shared_teachers_place_neither_fails_a_run_nor_is_used(
    tmp_path: Path,
) -> None:
    a = _config(method="eff-planner")
    file = _shared_file(tmp_path, a)
    ResultStore.open(tmp_path).initialise()
    file.mkdir(parents=True)
    counted = _run(a, tmp_path)
    assert counted.epochs == 2
    assert counted.notices[0] == (
        f"shared teacher {file} is not a file; not used: the run makes its own"
    )
    assert counted.notices[1].startswith(f"shared teacher {file} not written (")


def test_a_shared_teacher_of_another_planning_precision_is_not_used(tmp_path: Path) -> None:
    a = _config(method="eff-planner")
    _run(a, tmp_path)
    _rewrite(_shared_file(tmp_path, a), lambda s: s.update(planning_precision="int8"))
    took = _run(_config(method="mbtrpo"), tmp_path)
    assert took.epochs == 2
    assert "planned in int8, this run plans in float32; not used" in took.notices[0]
    # The first run's teacher stays: a run of the other precision may use it.
    assert torch.load(_shared_file(tmp_path, a), weights_only=True)["planning_precision"] == (
        "int8"
    )


def test_without_checkpoints_a_run_neither_takes_nor_leaves_a_teacher(tmp_path: Path) -> None:
    off = {"checkpoints.enabled": False}
    assert _run(_config(method="eff-planner", **off), tmp_path).epochs == 2
    assert not (tmp_path / "teachers").exists()
    assert _run(_config(method="mbtrpo"), tmp_path).epochs == 2  # none left to take
    assert (tmp_path / "teachers").exists()
    assert _run(_config(method="mbtrpo", **OTHER_TRANSFER, **off), tmp_path).epochs == 2


def test_a_shared_teacher_holds_plain_values_and_names_its_teacher(tmp_path: Path) -> None:
    from mbtrpo.provenance import code_version, source_fingerprint

    a = _config(method="eff-planner")
    _run(a, tmp_path)
    saved = torch.load(_shared_file(tmp_path, a), weights_only=True)  # no pickled class
    assert set(saved) == {
        "format",
        "teacher_id",
        "code_version",
        "source",
        "planning_precision",
        "state",
    }
    assert saved["format"] == FORMAT and saved["teacher_id"] == teacher_id(a)
    assert saved["code_version"] == code_version() and saved["source"] == source_fingerprint(
        task_files=()
    )
    assert saved["planning_precision"] == "float32" and len(saved["state"]["epochs"]) == 2
    moved = tmp_path / "teachers" / "task=pothole" / ("1" * 16) / "teacher.pt"
    moved.parent.mkdir()
    _shared_file(tmp_path, a).rename(moved)
    with pytest.raises(UnfitFile, match="not its folder's"):
        read_teacher(Location.of(moved))


def _variants_sweep(path: Path, **base: Any) -> Path:
    import yaml

    settings = {k: v for k, v in {**TINY, **SMALL}.items()} | base
    grid = {"tasks": ["pothole"], "methods": ["mbtrpo"], "seeds": [0, 1]}
    spec = {
        "name": path.stem,
        "base": settings,
        "grids": [grid, {**grid, "set": OTHER_TRANSFER}],
    }
    path.write_text(yaml.safe_dump(spec))
    return path


def test_runs_are_ordered_so_that_each_teacher_is_made_once(tmp_path: Path) -> None:
    sweep = load_sweep(_variants_sweep(tmp_path / "order.yaml"))
    trpo = _config(method="trpo")
    todo = [*sweep.configs, trpo]
    order = order_by_teacher(todo, Location.of(tmp_path / "out"))
    # The file's first run of each teacher, the run with none, then the rest, each after its
    # maker; the run ids are the file's.
    assert [c.run_id() for c in order.runs] == [
        c.run_id() for c in (todo[0], todo[1], trpo, todo[2], todo[3])
    ]
    assert order.after == [None, None, None, 0, 1]
    assert order.made_by == {todo[2].run_id(): todo[0].run_id(), todo[3].run_id(): todo[1].run_id()}
    assert order.in_store == set()
    # A teacher in the store already: its runs need not wait.
    _run(sweep.configs[0], tmp_path / "out")
    order = order_by_teacher(sweep.configs[1:], Location.of(tmp_path / "out"))
    assert order.in_store == {sweep.configs[2].run_id()}
    assert order.made_by == {sweep.configs[3].run_id(): sweep.configs[1].run_id()}
    # Written by other code (a commit since): as good as absent, so its runs wait for one maker.
    file = _shared_file(tmp_path / "out", sweep.configs[0])
    saved = torch.load(file, weights_only=True)
    torch.save({**saved, "source": "0" * 64}, file)
    order = order_by_teacher(sweep.configs[1:], Location.of(tmp_path / "out"))
    assert order.in_store == set()
    assert order.made_by == {sweep.configs[3].run_id(): sweep.configs[1].run_id()}
    assert [c.run_id() for c in order.first] == [c.run_id() for c in sweep.configs[1:3]]


@pytest.mark.parametrize("executor", ["processes", "ray"])
def test_a_sweep_of_transfer_variants_trains_each_teacher_once(
    tmp_path: Path, executor: str
) -> None:
    """Both executors: worker processes (a run waits for its teacher's maker alone) and Ray
    Tune (the makers' trials, then the others')."""
    path = _variants_sweep(tmp_path / "variants.yaml")
    out = tmp_path / "out"
    started = time.perf_counter()
    finished = run_sweep_cli(str(path), "--out", str(out), "--executor", executor)
    took = time.perf_counter() - started
    assert finished.returncode == 0, finished.stdout[-3000:] + finished.stderr[-3000:]
    assert "4 ok, 0 failed" in finished.stdout
    assert "shared teachers: 2 runs take the teacher that one of 2 earlier runs makes" in (
        finished.stdout
    )
    assert finished.stdout.count(": epoch 2: reward") == 2  # two teachers trained
    assert finished.stdout.count("its teacher is shared in the store") == 2
    assert len(list((out / "teachers").rglob("teacher.pt"))) == 2
    # Each seed's teacher was trained once: both variants carry its epochs' very wall times.
    runs = pd.read_parquet(out / "runs")[["run_id", "seed"]]
    curves = pd.read_parquet(out / "curves").merge(runs, on="run_id")
    teacher = curves[curves["stage"] == "teacher"]
    for _, seed in teacher.groupby("seed"):
        times = {tuple(rows["wall_time_s"]) for _, rows in seed.groupby("run_id")}
        assert len(times) == 1 and len(seed["run_id"].unique()) == 2
    assert check_store(out) == []
    resumed = run_sweep_cli(str(path), "--out", str(out), "--resume")
    assert resumed.returncode == 0 and "4 already finished, 0 to run" in resumed.stdout
    print(f"sweep of 4 transfer variants with shared teachers ({executor}): {took:.1f} s")


def test_a_dry_run_prices_a_shared_teacher_at_zero_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The paper's teacher budget, priced only (a dry run runs nothing).
    path = _variants_sweep(
        tmp_path / "dry.yaml", **{"teacher.epochs": 30, "teacher.steps_per_epoch": 512}
    )
    configs = load_sweep(path).configs
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--dry-run"]) == 0
    lines = _run_lines(capsys.readouterr().out, configs)
    for maker, later in ((configs[0], configs[2]), (configs[1], configs[3])):
        assert lines[maker.run_id()].endswith(" CPU-min")
        assert lines[later.run_id()].endswith(f" CPU-min, teacher shared with {maker.run_id()}")
        assert _minutes(lines[later.run_id()]) < _minutes(lines[maker.run_id()]) / 10
    assert not out.exists()

    # Once seed 0's first variant has run, its teacher is in the store.
    small = load_sweep(_variants_sweep(tmp_path / "small.yaml")).configs
    _run(small[0], out)
    assert main(["sweep", str(tmp_path / "small.yaml"), "--out", str(out), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    lines = _run_lines(printed, small)
    assert lines[small[0].run_id()].endswith(": finished")
    assert lines[small[1].run_id()].endswith(" CPU-min")
    assert lines[small[2].run_id()].endswith(" CPU-min, teacher in the store")
    assert lines[small[3].run_id()].endswith(f", teacher shared with {small[1].run_id()}")
    assert "effective_action teacher on pothole: shared, 0 s" in printed


def _run_lines(printed: str, configs: list[ExperimentConfig]) -> dict[str, str]:
    """The dry run's line of each run, by run id."""
    lines = printed.splitlines()
    return {c.run_id(): line for c in configs for line in lines if f"({c.run_id()})" in line}


def _minutes(line: str) -> float:
    return float(line.split("~")[1].split(" ")[0])


def test_on_ray_the_later_runs_start_only_once_every_maker_has_ended(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The two Tune experiments, without a Ray: the second is not started when Tune returned
    with a maker neither finished nor failed (a Ctrl-C)."""
    from mbtrpo.sweep import ray_tune
    from mbtrpo.sweep.reports import SweepLines
    from mbtrpo.sweep.run import _run_on_ray

    sweep = load_sweep(_variants_sweep(tmp_path / "ray.yaml"))
    store = ResultStore.open(tmp_path / "out")
    order = order_by_teacher(sweep.configs, store.root)
    parts: list[tuple[list[str], str]] = []
    interrupted = {"now": True}

    def fit(sweep: Any, todo: list[ExperimentConfig], *args: Any) -> list[Any]:
        parts.append(([c.run_id() for c in todo], args[-1] if len(args) == 5 else ""))
        return [] if interrupted["now"] else [(config, "failed") for config in todo]

    monkeypatch.setattr(ray_tune, "connect", lambda *args: "127.0.0.1:1")
    monkeypatch.setattr(ray_tune, "check_storage", lambda *args, **kw: None)
    monkeypatch.setattr(ray_tune, "check_resources", lambda *args, **kw: None)
    monkeypatch.setattr(ray_tune, "one_node", lambda where: True)
    monkeypatch.setattr(ray_tune, "fit", fit)
    makers = [c.run_id() for c in order.first]
    lines = SweepLines(len(order.runs))
    assert _run_on_ray(sweep, order, store, str(store.root), None, False, lines) == []
    assert parts == [(makers, "")]  # stopped after the makers' part
    parts.clear()
    interrupted["now"] = False  # the makers ended (failed: the later runs make their own)
    assert len(_run_on_ray(sweep, order, store, str(store.root), None, False, lines)) == 4
    assert parts == [(makers, ""), ([c.run_id() for c in order.then], "-shared-teachers")]


def test_a_shared_teacher_that_cannot_be_continued_is_replaced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run whose shared teacher does not replay makes its own, and its teacher replaces the
    shared one: the next run of that teacher id takes it again instead of failing once more."""
    import mbtrpo.core.teacher as teacher_module
    from mbtrpo.core.checkpoint import ResumeError

    first = _config(method="mbtrpo")
    _run(first, tmp_path)
    file = teacher_file(Location.of(tmp_path), "pothole", shared_teacher_id(first) or "")
    before = file.path.stat().st_mtime_ns
    real_replay = teacher_module.replay

    def refuses(*args: Any) -> Any:
        raise ResumeError("the environment replays differently")

    monkeypatch.setattr(teacher_module, "replay", refuses)
    second = _config(method="mbtrpo", **OTHER_TRANSFER)
    made = _run(second, tmp_path)
    assert made.epochs == first.teacher.epochs  # it made its own teacher
    assert file.path.stat().st_mtime_ns != before  # and shared it in place of the other
    monkeypatch.setattr(teacher_module, "replay", real_replay)
    third = _run(_config(method="mbtrpo", **{"transfer.samples": 50}), tmp_path)
    assert third.epochs == 0  # the replaced teacher is taken
