"""What a run trained is kept, loads back, and plays: artefacts, evaluate, render, --import."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import torch
from PIL import Image

from mbtrpo.cli import main
from mbtrpo.run.artifacts import load_run
from tests.conftest import TINY_CLI_FLAGS

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("artifacts") / "r"
    for method in ("mbtrpo", "rs-planner"):
        argv = ["run", "--method", method, "--epochs", "1", "--out", str(out), "--quiet"]
        assert main([*argv, *TINY_CLI_FLAGS]) == 0
    return out


def _run_id(results: Path, method: str) -> str:
    runs = pd.read_parquet(results / "runs")
    return str(runs.loc[runs["method"] == method, "run_id"].iloc[0])


def test_a_learner_run_keeps_model_clone_and_policy(results: Path) -> None:
    run_id = _run_id(results, "mbtrpo")
    runs = pd.read_parquet(results / "runs")
    folder = results / runs.loc[runs["run_id"] == run_id, "artifacts"].iloc[0]
    assert folder == results / "artifacts" / "task=pothole" / "method=mbtrpo" / run_id
    names = {path.name for path in folder.iterdir()}
    assert names == {
        "config.json",
        "dynamics.pt",
        "cloned_policy.pt",
        "trpo_policy.pt",  # weights only, and the normaliser's arrays: no pickle to load
        "vecnormalize.npz",
    }
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".")]  # no staging left

    run = load_run(results, run_id)
    assert run.config.method == "mbtrpo" and run.config.run_id() == run_id
    assert run.model is not None and run.planner is not None and run.policy is not None
    plan = run.planner.plan(torch.tensor([5.0, 5.0]))
    assert plan.action.shape == (2,)
    # The saved clone is the policy TRPO started from: same weights as the clone's file.
    assert run.cloned_policy is not None and run.cloned_statistics is not None
    action, _ = run.policy.predict(run.normalise(np.array([[5.0, 5.0]], dtype=np.float32)))
    assert action.shape == (1, 2)


def test_a_teacher_run_keeps_its_model(results: Path) -> None:
    run = load_run(results, _run_id(results, "rs-planner"))
    assert run.policy is None and run.cloned_policy is None and run.model is not None


def test_evaluate_prints_a_return_and_writes_nothing(results: Path, capsys) -> None:
    before = sorted(p for p in results.rglob("*"))
    run_id = _run_id(results, "mbtrpo")
    assert main(["evaluate", str(results), run_id, "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert f"run {run_id} (mbtrpo on pothole, policy, deterministic): return" in out
    assert "over 2 episodes" in out
    assert main(["evaluate", str(results), run_id, "--episodes", "1", "--teacher"]) == 0
    assert "teacher" in capsys.readouterr().out
    assert sorted(p for p in results.rglob("*")) == before


def test_render_writes_a_gif_of_more_than_one_frame(results: Path, tmp_path: Path) -> None:
    gif = tmp_path / "episode.gif"
    assert main(["render", str(results), _run_id(results, "rs-planner"), "--out", str(gif)]) == 0
    with Image.open(gif) as image:
        assert image.n_frames > 1


def test_a_rendered_halfcheetah_stays_in_view_when_it_has_run_far(tmp_path: Path) -> None:
    import ctypes.util
    import subprocess
    import sys

    if not any(ctypes.util.find_library(name) for name in ("EGL", "OSMesa")):
        pytest.skip("no EGL or OSMesa: MuJoCo cannot render here")
    # In a process of its own: the OpenGL backend is chosen before MuJoCo first loads.
    script = """
from mbtrpo.run.video import choose_headless_gl
choose_headless_gl()
from mbtrpo.tasks import make_task
env = make_task("halfcheetah").make_env(render_mode="rgb_array")
env.reset(seed=0)
env.render()  # an episode's first frame, where the cheetah starts
qpos = env.unwrapped.data.qpos.copy()
qpos[0] = 20.0  # 20 m along the track: a second of Figure 9's policies
env.unwrapped.set_state(qpos, env.unwrapped.data.qvel.copy())
frame = env.render().astype(int)
# The cheetah's tan body against the floor's black and pale green squares.
print(int(((frame[..., 0] > 150) & (frame[..., 0] > frame[..., 1] + 30)).sum()))
"""
    shown = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert shown.returncode == 0, shown.stderr[-800:]
    assert int(shown.stdout.split()[-1]) > 500  # v5's free camera shows none of it there


@pytest.mark.slow  # a 1000-step HalfCheetah episode, planned and rendered: minutes on 2 cores
def test_render_writes_an_mp4_of_a_halfcheetah_run_or_says_what_to_install(tmp_path: Path) -> None:
    import ctypes.util
    import os
    import subprocess
    import sys

    out = tmp_path / "cheetah"
    tiny = ["--set", "teacher.steps_per_epoch=16", "--set", "teacher.pretrain_samples=100"]
    tiny += ["--set", "dynamics.pretrain_epochs=1", "--set", "random_shooting.num_sequences=8"]
    tiny += ["--set", "random_shooting.horizon=2"]
    argv = ["run", "--task", "halfcheetah", "--method", "rs-planner", "--epochs", "1", *tiny]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    run_id = _run_id(out, "rs-planner")
    video = tmp_path / "cheetah.mp4"
    unset = ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")
    env = {k: v for k, v in os.environ.items() if k not in unset}
    finished = subprocess.run(
        [sys.executable, "-m", "mbtrpo", "render", str(out), run_id, "--out", str(video)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    if not any(ctypes.util.find_library(name) for name in ("EGL", "OSMesa")):
        assert finished.returncode == 2 and "needs EGL or OSMesa" in finished.stderr
        return
    assert finished.returncode == 0, finished.stderr[-800:]
    import imageio.v2 as imageio

    with imageio.get_reader(video, format="FFMPEG") as frames:
        first = frames.get_data(0)
        count = frames.count_frames()
    assert first.shape == (480, 480, 3) and count > 100  # the whole 1000-step episode
    assert f"one episode of run {run_id}" in finished.stdout


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "{r}", "0000000000000000"], "holds no run 0000000000000000"),
        (["render", "{r}", "{mbtrpo}", "--out", "x.avi"], "write a .gif or .mp4"),
        (["evaluate", "{r}", "{mbtrpo}", "--episodes", "0"], "--episodes 0"),
    ],
)
def test_bad_replay_input_is_one_line(argv: list[str], message: str, results: Path, capsys) -> None:
    filled = [a.format(r=results, mbtrpo=_run_id(results, "mbtrpo")) for a in argv]
    with pytest.raises(SystemExit) as exit_info:
        main(filled)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_artifacts_can_be_switched_off(tmp_path: Path) -> None:
    out = tmp_path / "r"
    argv = ["run", "--method", "rs-planner", "--epochs", "1", "--out", str(out), "--quiet"]
    assert main([*argv, *TINY_CLI_FLAGS, "--set", "artifacts=false"]) == 0
    assert not (out / "artifacts").exists()
    assert pd.read_parquet(out / "runs")["artifacts"].isna().all()


def test_a_user_task_runs_from_the_command_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    argv = ["run", "--import", str(ROOT / "examples" / "pendulum_task.py"), "--task", "pendulum"]
    argv += ["--epochs", "1", "--out", str(out), "--quiet", *TINY_CLI_FLAGS]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "eff-planner on pendulum" in printed
    assert "goal" not in printed and "collision" not in printed  # Pendulum defines neither


def test_force_runs_a_finished_run_again_replacing_its_rows(tmp_path: Path, capsys) -> None:
    import pyarrow.parquet as pq

    out = tmp_path / "r"
    argv = ["run", "--method", "rs-planner", "--epochs", "1", "--out", str(out), "--quiet"]
    assert main([*argv, *TINY_CLI_FLAGS]) == 0
    from mbtrpo.results.schema import ROWS_DIGEST_KEY, rows_digest

    (runs_file,) = (out / "runs").rglob("*.parquet")
    table = pq.read_table(runs_file)
    index = table.schema.get_field_index("code_version")
    older = table.set_column(index, "code_version", [["an-older-commit"]])
    # As other code would have written it: its row's digest is of its own values.
    older = older.replace_schema_metadata({ROWS_DIGEST_KEY: rows_digest(older).encode()})
    pq.write_table(older, runs_file)
    capsys.readouterr()
    assert main([*argv, *TINY_CLI_FLAGS]) == 0
    captured = capsys.readouterr()
    assert "already finished" in captured.out
    assert "was made by code an-older-commit" in captured.err and "--force" in captured.err
    assert main([*argv, *TINY_CLI_FLAGS, "--force"]) == 0
    assert "already finished" not in capsys.readouterr().out
    runs = pd.read_parquet(out / "runs")
    assert len(runs) == 1 and runs["code_version"].iloc[0] != "an-older-commit"
    curves = pd.read_parquet(out / "curves")
    assert not curves.duplicated(["run_id", "stage", "step"]).any()


def test_damaged_artefacts_are_named_and_repaired(results: Path, tmp_path: Path, capsys) -> None:
    import shutil

    store = tmp_path / "r"
    shutil.copytree(results, store)
    run_id = _run_id(store, "mbtrpo")
    folder = store / "artifacts" / "task=pothole" / "method=mbtrpo" / run_id
    (folder / "dynamics.pt").write_bytes(b"truncated")
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", str(store), run_id, "--teacher"])
    assert exit_info.value.code == 2
    # Refused before it is opened: its size and SHA-256 are not what the runs row recorded.
    assert "its artefact dynamics.pt is not the file its runs row recorded" in (
        capsys.readouterr().err
    )
    assert main(["check", str(store)]) == 1
    assert f"{folder}: artefact dynamics.pt is not as written" in capsys.readouterr().out

    (folder / "config.json").unlink()
    assert main(["check", str(store)]) == 1
    assert f"{folder}: artefacts without config.json" in capsys.readouterr().out
    assert main(["check", str(store), "--repair"]) == 0
    assert (
        not folder.exists()
        and not (store / "runs")
        .joinpath("task=pothole", "method=mbtrpo", f"{run_id}.parquet")
        .exists()
    )  # the run moved aside whole: it runs again on the next `run`
    assert main(["check", str(store)]) == 0


def _aged(store: Path, run_id: str) -> None:
    """The run's runs row as mbtrpo wrote it before rows sealed their files: without the size
    and SHA-256 columns and without the digest of its values."""
    (runs_file,) = (store / "runs").rglob(f"{run_id}.parquet")
    table = pq.read_table(runs_file)
    sealing = [name for name in table.column_names if name.endswith(("_bytes", "_sha256"))]
    pq.write_table(table.drop_columns(sealing).replace_schema_metadata(None), runs_file)


@pytest.mark.parametrize(
    ("damage", "evaluate_says", "check_says"),
    [
        ("dynamics.pt", "its artefacts lack dynamics.pt", "artefacts without dynamics.pt"),
        ("config.json", "its artefact config.json is not a configuration",
         "config.json: not a configuration"),
        # Another run's settings under this run's id: evaluate used them without a word.
        ("edited config.json", "its artefact config.json is the configuration of run",
         "config.json: the configuration of run"),
        ("truncated dynamics.pt", "its artefact dynamics.pt is not a whole archive",
         "dynamics.pt: not a whole archive"),
        ("truncated cloned_policy.pt", "its artefact cloned_policy.pt is not a whole archive",
         "cloned_policy.pt: not a whole archive"),
        ("truncated trpo_policy.pt", "its artefact trpo_policy.pt is not a whole archive",
         "trpo_policy.pt: not a whole archive"),
        ("truncated vecnormalize.npz", "its artefact vecnormalize.npz is not a whole archive",
         "vecnormalize.npz: not a whole archive"),
        ("altered dynamics.pt", "its artefact dynamics.pt is not a whole archive (member",
         "dynamics.pt: not a whole archive (member"),
    ],
)  # fmt: skip
def test_damaged_artefacts_of_a_row_before_the_manifest_are_named(
    damage: str, evaluate_says: str, check_says: str, results: Path, tmp_path: Path, capsys
) -> None:
    # A row written before artifacts_sha256: only the files themselves can tell (a truncated
    # archive passed the check, and evaluate did not say which file it could not read).
    import shutil

    store = tmp_path / "r"
    shutil.copytree(results, store)
    run_id = _run_id(store, "mbtrpo")
    _aged(store, run_id)
    folder = store / "artifacts" / "task=pothole" / "method=mbtrpo" / run_id
    if damage == "dynamics.pt":
        (folder / damage).unlink()
    elif damage.startswith("truncated "):
        file = folder / damage.split()[1]
        file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    elif damage.startswith("altered "):  # one byte of the weights: the member's CRC-32 tells
        file = folder / damage.split()[1]
        data = bytearray(file.read_bytes())
        data[len(data) // 2] ^= 0xFF
        file.write_bytes(bytes(data))
    elif damage == "edited config.json":
        settings = json.loads((folder / "config.json").read_text())
        settings["seed"] = settings["seed"] + 5
        (folder / "config.json").write_text(json.dumps(settings))
    else:
        (folder / damage).write_text("not json")
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", str(store), run_id])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert f"run {run_id}: {evaluate_says}" in err and len(err.strip().splitlines()) == 1, err
    assert main(["check", str(store)]) == 1
    assert check_says in capsys.readouterr().out


def _in_the_old_format(results: Path, tmp_path: Path) -> tuple[Path, str, Path]:
    """A copy of ``results`` whose mbtrpo run keeps its policy as earlier mbtrpo wrote it: sb3's
    own ``trpo.zip`` and a pickled VecNormalize (the writer those runs used, kept here)."""
    import shutil

    store = tmp_path / "old"
    shutil.copytree(results, store)
    run_id = _run_id(store, "mbtrpo")
    folder = store / "artifacts" / "task=pothole" / "method=mbtrpo" / run_id
    run = load_run(store, run_id)
    assert run.policy is not None and run.normaliser is not None
    run.policy.save(folder / "trpo.zip")
    run.normaliser.save(str(folder / "vecnormalize.pkl"))
    (folder / "trpo_policy.pt").unlink()
    (folder / "vecnormalize.npz").unlink()
    _aged(store, run_id)
    return store, run_id, folder


def test_pickled_artefacts_load_only_when_trusted(results: Path, tmp_path: Path, capsys) -> None:
    from mbtrpo.results.store import ResultsError
    from mbtrpo.run.replay import evaluate_run

    store, run_id, _ = _in_the_old_format(results, tmp_path)
    with pytest.raises(ResultsError, match="--trust-pickles") as refused:
        load_run(store, run_id)
    assert "\n" not in str(refused.value)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", str(store), run_id, "--episodes", "2"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--trust-pickles" in err[0], err
    assert main(["check", str(store)]) == 0  # an earlier format, not damage

    trusted = load_run(store, run_id, trust_pickles=True)
    new = load_run(results, run_id)
    assert trusted.policy is not None and new.policy is not None
    old_weights, new_weights = trusted.policy.policy.state_dict(), new.policy.policy.state_dict()
    assert old_weights.keys() == new_weights.keys()
    assert all(torch.equal(old_weights[key], new_weights[key]) for key in old_weights)
    assert evaluate_run(trusted, 2, seed=3) == evaluate_run(new, 2, seed=3)
    capsys.readouterr()
    assert main(["evaluate", str(store), run_id, "--episodes", "2", "--trust-pickles"]) == 0
    old_line = capsys.readouterr().out
    assert main(["evaluate", str(results), run_id, "--episodes", "2"]) == 0
    assert capsys.readouterr().out == old_line


def _serialized_payload(marker: Path) -> str:
    import base64
    import pickle

    from tests.test_crafted_store import _Payload

    return base64.b64encode(pickle.dumps(_Payload(marker))).decode()


def test_a_pickle_payload_in_artefacts_never_runs(results: Path, tmp_path: Path, capsys) -> None:
    import json
    import pickle
    import zipfile

    from mbtrpo.results.store import ResultsError
    from tests.test_crafted_store import _Payload

    store, run_id, folder = _in_the_old_format(results, tmp_path)
    marker = tmp_path / "payload-ran"
    # sb3's zip: its `data` entry holds cloudpickled objects, unpickled by TRPO.load.
    with zipfile.ZipFile(folder / "trpo.zip") as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    data["policy_class"][":serialized:"] = _serialized_payload(marker)
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(folder / "trpo.zip", "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(ResultsError, match="--trust-pickles"):
        load_run(store, run_id)
    with pytest.raises(SystemExit):
        main(["evaluate", str(store), run_id])
    assert not marker.exists()
    # The payload is live: trusting the store runs it (so the refusal is what kept it unrun).
    with pytest.raises(ResultsError):
        load_run(store, run_id, trust_pickles=True)
    assert marker.exists()
    marker.unlink()

    # The files read now cannot carry one either: each refuses the payload unrun.
    fresh = results / "artifacts" / "task=pothole" / "method=mbtrpo" / run_id
    (folder / "trpo.zip").unlink()
    (folder / "vecnormalize.pkl").unlink()
    read_now = ("trpo_policy.pt", "vecnormalize.npz", "dynamics.pt", "cloned_policy.pt")
    for name in read_now:
        for kept in read_now:
            (folder / kept).write_bytes((fresh / kept).read_bytes())
        if name == "vecnormalize.npz":  # an object array: a pickle inside the .npz
            np.savez(folder / name, obs_mean=np.array([_Payload(marker)], dtype=object))
        elif name == "trpo_policy.pt":  # a bare pickle
            (folder / name).write_bytes(pickle.dumps(_Payload(marker)))
        else:  # a torch file whose pickle names os.system
            torch.save({"state_dict": {}, "state_dim": _Payload(marker)}, folder / name)
        # A bare pickle is no zip archive: refused before torch opens it.
        with pytest.raises(ResultsError, match=r"cannot be read|is not a whole archive"):
            load_run(store, run_id)
        assert not marker.exists(), name


def test_a_shipped_store_keeps_the_artefacts_of_the_runs_named(
    results: Path, tmp_path: Path, capsys
) -> None:
    from analysis.ship_store import main as ship_main

    kept, other = _run_id(results, "mbtrpo"), _run_id(results, "rs-planner")
    shipped = tmp_path / "shipped"
    assert ship_main([str(results), str(shipped), "--keep-artifacts", kept]) == 0
    assert (shipped / "artifacts/task=pothole/method=mbtrpo" / kept / "trpo_policy.pt").is_file()
    assert not (shipped / "artifacts/task=pothole/method=rs-planner").exists()
    runs = pd.read_parquet(shipped / "runs").set_index("run_id")
    assert runs.loc[kept, "artifacts"] and runs.loc[kept, "artifacts_sha256"]
    assert pd.isna(runs.loc[other, "artifacts"])
    assert main(["check", str(shipped)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(shipped), kept, "--episodes", "1"]) == 0
    # A run id that is not a finished run of the store, or one without its artefacts, is
    # refused before anything is written: the earlier target stays as it was.
    kept_folder = shipped / "artifacts/task=pothole/method=mbtrpo" / kept
    without = [str(shipped), str(tmp_path / "again"), "--keep-artifacts", other]
    for argv, said in (
        ([str(results), str(shipped), "--keep-artifacts", "0" * 16], "not a finished run"),
        (without, "holds no artefacts"),
    ):
        assert ship_main(argv) == 2
        assert said in capsys.readouterr().err
        assert kept_folder.is_dir() and not (tmp_path / "again").exists()
