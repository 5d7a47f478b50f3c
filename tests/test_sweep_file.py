"""Sweep files: expansion, includes, validation with one-line errors and exit code 2."""

from pathlib import Path

import pytest
import yaml

from mbtrpo.cli import main
from mbtrpo.sweep.files import SweepFileError, load_sweep
from tests.conftest import TINY
from tests.sweep_helpers import REPO, write_sweep


def test_grid_expands_task_method_seed_and_overrides(tmp_path: Path) -> None:
    path = write_sweep(
        tmp_path / "s.yaml",
        [
            {"tasks": ["pothole"], "methods": ["rs-planner", "eff-planner"], "seeds": [0, 1, 2]},
            {
                "tasks": ["pothole"],
                "methods": ["eff-planner"],
                "seeds": [0],
                "set": {"teacher.aggregation": False},
            },
        ],
    )
    sweep = load_sweep(path)
    assert len(sweep.configs) == 7
    assert {c.experiment for c in sweep.configs} == {"s"}
    assert sum(not c.teacher.aggregation for c in sweep.configs) == 1
    assert all(c.teacher.epochs == 2 for c in sweep.configs)  # base applied


def test_duplicates_across_grids_run_once(tmp_path: Path) -> None:
    grid = {"tasks": ["pothole"], "methods": ["rs-planner"], "seeds": [0]}
    assert len(load_sweep(write_sweep(tmp_path / "s.yaml", [grid, grid])).configs) == 1


def test_paper_sweep_includes_every_artefact() -> None:
    paper = load_sweep(REPO / "sweeps" / "paper.yaml")
    parts = ["table1_fig4_fig6_fig7.yaml", "fig5.yaml", "fig8.yaml", "fig9.yaml"]
    total = sum(len(load_sweep(REPO / "sweeps" / part).configs) for part in parts)
    assert len(paper.configs) == total
    fig8 = load_sweep(REPO / "sweeps" / "fig8.yaml")
    assert {c.method for c in fig8.configs} == {"trpo", "mbmf", "mbtrpo"}
    assert len({c.seed for c in fig8.configs}) == 10


@pytest.mark.parametrize(
    "name",
    ["smoke", "table1_planners", "table1_fig4_fig6_fig7", "table1_int8", "fig5", "fig8", "fig9"],
)
def test_shipped_sweep_files_are_valid(name: str) -> None:
    assert load_sweep(REPO / "sweeps" / f"{name}.yaml").configs


def test_the_int8_table1_sweep_is_the_float32_one_with_int8_planning() -> None:
    float32 = load_sweep(REPO / "sweeps" / "table1_fig4_fig6_fig7.yaml").configs
    int8 = load_sweep(REPO / "sweeps" / "table1_int8.yaml").configs
    planners = [c for c in float32 if c.method != "trpo"]
    assert len(int8) == len(planners) == 9
    assert {c.dynamics.planning_precision for c in int8} == {"int8"}
    as_float32 = {
        c.model_copy(
            update={
                "experiment": "x",
                "dynamics": c.dynamics.model_copy(update={"planning_precision": "float32"}),
            }
        ).run_id()
        for c in int8
    }
    assert as_float32 == {c.model_copy(update={"experiment": "x"}).run_id() for c in planners}


def test_gpus_per_trial_is_read(tmp_path: Path) -> None:
    path = tmp_path / "gpu.yaml"
    path.write_text(
        "name: g\ngpus_per_trial: 0.25\n"
        "grids:\n  - {tasks: [pothole], methods: [trpo], seeds: [0]}\n"
    )
    assert load_sweep(path).gpus_per_trial == 0.25


BAD = [
    ("name: x\ngrids: []\ncolour: red\n", "colour: unknown key"),
    ("name: x\ngrids:\n  - {tasks: [pothole], methods: [magic], seeds: [0]}\n", "grids.0.methods"),
    ("name: x\ngrids:\n  - {tasks: [pothole], methods: [trpo], seeds: []}\n", "grids.0.seeds"),
    ("name: x\ngrids:\n  - {tasks: [mars], methods: [trpo], seeds: [0]}\n", "unknown task 'mars'"),
    (
        "name: x\ngrids:\n  - {tasks: [pothole], methods: [trpo], seeds: [0],"
        " set: {learner.timesteps: -5}}\n",
        "grids[0]: learner.timesteps",
    ),
    (
        "name: x\nbase: {teacher: {epochs: many}}\ngrids:\n"
        "  - {tasks: [pothole], methods: [trpo], seeds: [0]}\n",
        "teacher.epochs",
    ),
    ("name: x\ngrids: []\n", "no experiments"),
    ("name: x\ngpus_per_trial: -1\ngrids: []\n", "gpus_per_trial"),
    ("name: x\ninclude: [missing.yaml]\n", "cannot read"),
    ("name: [unclosed\n", "not valid YAML at line"),
    ("- a list\n", "expected a mapping"),
    # What the grids set for each run, set again: 9 runs became 1, or the value was dropped.
    (
        "name: x\ngrids:\n  - {tasks: [pothole], methods: [rs-planner, trpo], seeds: [0, 1, 2],"
        " set: {seed: 5}}\n",
        "grids[0].set.seed: the grid's seeds set it",
    ),
    (
        "name: x\ngrids:\n  - {tasks: [pothole], methods: [trpo], seeds: [0],"
        " set: {method: mbtrpo}}\n",
        "grids[0].set.method: the grid's methods set it",
    ),
    (
        "name: x\nbase: {task: halfcheetah}\ngrids:\n"
        "  - {tasks: [pothole], methods: [trpo], seeds: [0]}\n",
        "base.task: the file sets it for each run, not its base",
    ),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_sweep_files(text: str, message: str, tmp_path: Path, capsys) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SweepFileError, match=None) as error:
        load_sweep(path)
    assert message in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", str(path), "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_missing_sweep_file_exits_2(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", str(tmp_path / "nope.yaml")])
    assert exit_info.value.code == 2
    assert "cannot read" in capsys.readouterr().err


def test_a_head_local_path_is_refused_when_the_cluster_has_other_nodes(monkeypatch) -> None:
    import ray

    from mbtrpo.sweep.errors import SweepError
    from mbtrpo.sweep.ray_tune import check_storage

    nodes = [
        {"NodeManagerAddress": "10.0.0.1", "Alive": True},
        {"NodeManagerAddress": "10.0.0.2", "Alive": True},
    ]
    monkeypatch.setattr(ray, "nodes", lambda: nodes)
    with pytest.raises(SweepError, match="local path but the cluster has 2 nodes"):
        check_storage("/home/me/results", local=False)
    check_storage("/home/me/results", local=True)  # --shared-storage or a local Ray
    monkeypatch.setattr(ray, "nodes", lambda: nodes[:1])
    check_storage("/home/me/results", local=False)  # a one-node cluster is fine


def test_workers_are_reused_only_where_every_trial_runs_on_this_machine(monkeypatch) -> None:
    import ray

    from mbtrpo.sweep.ray_tune import one_node

    head = {"NodeManagerAddress": "127.0.0.1", "Alive": True}
    gone = {"NodeManagerAddress": "127.0.0.1", "Alive": False}
    monkeypatch.setattr(ray, "nodes", lambda: [head, gone])
    assert one_node("local")
    assert one_node("127.0.0.1:6379")  # a head kept up on loopback, alone
    assert not one_node("10.0.0.1:6379")  # another machine's head: nodes may join any time
    assert not one_node("ray://127.0.0.1:10001")
    monkeypatch.setattr(ray, "nodes", lambda: [head, {**head, "NodeManagerAddress": "127.0.0.2"}])
    assert not one_node("127.0.0.1:6379")  # a second node joined


def test_the_sweep_driver_does_not_import_the_training_stack() -> None:
    # The driver only schedules trials and validates configurations (Pothole layouts and all);
    # torch and sb3 would add about 1.5 s to every sweep's start-up (benchmarks/sweep_scaling.py's
    # startup_s). A fresh interpreter: this one has them imported.
    import subprocess
    import sys

    code = (
        "import sys, mbtrpo.cli, mbtrpo.sweep.ray_tune, mbtrpo.sweep.tune; "
        "from mbtrpo.sweep.files import load_sweep; "
        "load_sweep('sweeps/readings.yaml'); load_sweep('sweeps/fig9_multiseed_seed0.yaml'); "
        "print(sorted(m for m in ('torch', 'sb3_contrib', 'stable_baselines3') "
        "if m in sys.modules))"
    )
    imported = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO
    ).stdout.strip()
    assert imported == "[]"


def test_a_trial_size_no_node_holds_is_refused(monkeypatch) -> None:
    import ray

    from mbtrpo.sweep.errors import SweepError
    from mbtrpo.sweep.ray_tune import check_resources

    nodes = [
        {"Alive": True, "Resources": {"CPU": 2.0}},
        {"Alive": True, "Resources": {"CPU": 8.0, "GPU": 1.0}},
        {"Alive": False, "Resources": {"CPU": 64.0}},
    ]
    monkeypatch.setattr(ray, "nodes", lambda: nodes)
    check_resources(8, 0.5)
    with pytest.raises(SweepError, match="cpus_per_trial 1000: no node has that many CPUs"):
        check_resources(1000, 0)
    with pytest.raises(SweepError, match="gpus_per_trial 2: no node has that many GPUs"):
        check_resources(1, 2)
    check_resources(1000, 0, local=False)  # a cluster's autoscaler may add the node: a warning


def test_dry_run_lists_finished_and_pending_runs_and_writes_nothing(tmp_path: Path, capsys) -> None:
    from tests.conftest import TINY_CLI_FLAGS

    out = tmp_path / "out"
    argv = ["run", "--method", "rs-planner", "--epochs", "1", "--out", str(out), "--quiet"]
    assert main([*argv, *TINY_CLI_FLAGS, "--set", "experiment=dry"]) == 0
    spec = {
        "name": "dry",
        "base": {k: v for k, v in TINY.items() if k != "teacher.epochs"} | {"teacher.epochs": 1},
        "grids": [{"tasks": ["pothole"], "methods": ["rs-planner", "trpo"], "seeds": [0]}],
    }
    path = tmp_path / "dry.yaml"
    path.write_text(yaml.safe_dump(spec))
    before = sorted(out.rglob("*"))
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "pothole/rs-planner/seed0" in printed and ": finished" in printed
    assert "pothole/trpo/seed0" in printed and "to run, ~" in printed
    assert "random_shooting on pothole" not in printed  # only the rates of runs to run
    assert "TRPO on pothole: 0.67 ms/step (default)" in printed
    assert "estimate:" in printed and "CPU-hours" in printed
    assert sorted(out.rglob("*")) == before


def test_a_sweeps_epoch_lines_show_only_the_metrics_the_task_defines(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from mbtrpo.config.experiment import ExperimentConfig
    from mbtrpo.core.teacher_state import EpochMetrics
    from mbtrpo.sweep.reports import SweepLines, epoch_report

    fields = {name: 0 for name in EpochMetrics.__dataclass_fields__}
    metrics = EpochMetrics(**{**fields, "epoch": 3, "reward": 12.4, "goals": 5, "collisions": 2})
    lines = SweepLines(2)
    for task in ("pothole", "halfcheetah"):
        lines.reported(ExperimentConfig(task=task, method="eff-planner"), epoch_report(metrics))
    printed = capsys.readouterr().out.splitlines()
    assert printed == [
        "[0/2] default/pothole/eff-planner/seed0: epoch 3: reward 12, goals 5, collisions 2",
        "[0/2] default/halfcheetah/eff-planner/seed0: epoch 3: reward 12",
    ]


def test_a_dry_run_says_when_a_trial_needs_more_cpus_than_the_machine_has(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mbtrpo.sweep.processes import usable_cpus

    spec = {
        "name": "big",
        "cpus_per_trial": usable_cpus() + 1,
        "base": TINY,
        "grids": [{"tasks": ["pothole"], "methods": ["rs-planner"], "seeds": [0]}],
    }
    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert f"this machine has {usable_cpus()} CPUs, so no run could start here" in printed
    assert not (tmp_path / "o").exists()


def test_a_dry_run_starts_no_more_trials_than_it_has_runs_to_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mbtrpo.sweep.processes import usable_cpus

    spec = {
        "name": "small",
        "cpus_per_trial": 0.25,  # room for 4 trials per core: only the one run starts
        "base": TINY,
        "grids": [{"tasks": ["pothole"], "methods": ["rs-planner"], "seeds": [0]}],
    }
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--dry-run"]) == 0
    assert f"(1 trial at a time on {usable_cpus()} cores)" in capsys.readouterr().out


def test_a_dry_runs_hours_are_never_fewer_than_its_longest_run(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Figure 5's piece: one fresh-set run of ~39 CPU-minutes beside three short ones. Spread
    # over the cores it would be 0.5 h on 2 cores (less on more), but a run cannot be split.
    piece = str(REPO / "sweeps" / "fig5_multiseed_seed0.yaml")
    assert main(["sweep", piece, "--out", "/nonexistent-dry-run-store", "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "~38.8 CPU-min" in printed
    assert "estimate: 1.0 CPU-hours, about 0.6 h here" in printed


def test_a_file_included_many_times_is_read_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # d0 includes d1 twice, d1 includes d2 twice, ...: 2^20 inclusions of d20 by path, which
    # were each read again (the load took hours past 15 levels); each file is read once now.
    import mbtrpo.sweep.files

    depth = 20
    for level in range(depth):
        below = f"d{level + 1}.yaml"
        (tmp_path / f"d{level}.yaml").write_text(f"name: d{level}\ninclude: [{below}, {below}]\n")
    write_sweep(tmp_path / f"d{depth}.yaml", [{"tasks": ["pothole"], "methods": ["rs-planner"],
                                              "seeds": [0, 1]}])  # fmt: skip
    reads: list[str] = []
    real_read = mbtrpo.sweep.files.read_spec

    def counted(path: Path, *args: object, **kwargs: object) -> object:
        reads.append(Path(path).name)
        return real_read(path, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(mbtrpo.sweep.files, "read_spec", counted)
    sweep = load_sweep(tmp_path / "d0.yaml")
    assert sorted(reads) == sorted(f"d{level}.yaml" for level in range(depth + 1))
    assert [config.seed for config in sweep.configs] == [0, 1]
