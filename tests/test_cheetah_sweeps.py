"""The HalfCheetah sweeps in pieces (Figures 5 and 9, the zoo check): what each piece holds."""

import json
from collections import Counter

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.sweep.files import Sweep, load_sweep
from tests.sweep_helpers import REPO
from tests.test_learner_preset import ZOO

SWEEPS = REPO / "sweeps"


def _pieces(prefix: str) -> list[Sweep]:
    return [load_sweep(path) for path in sorted(SWEEPS.glob(f"{prefix}_seed*.yaml"))]


def _label(config: ExperimentConfig) -> str:
    if config.method == "eff-planner":
        return f"eff-planner/{config.effective_action.replanning}"
    return config.method


def test_the_zoo_sweep_runs_the_preset_beside_our_defaults() -> None:
    configs = load_sweep(SWEEPS / "cheetah_trpo_zoo.yaml").configs
    assert len(configs) == 6 and {c.method for c in configs} == {"trpo"}
    zoo = [c for c in configs if c.learner.normalize_rewards]
    ours = [c for c in configs if not c.learner.normalize_rewards]
    assert sorted(c.seed for c in zoo) == sorted(c.seed for c in ours) == [0, 1, 2]
    for config in zoo:
        learner = json.loads(config.canonical_json())["learner"]
        assert {key: learner[key] for key in ZOO} == ZOO
    for config in ours:
        assert config.learner.timesteps == 1_000_000 and config.learner.n_envs == 1


def test_the_zoo_preset_piece_is_the_zoo_half_of_the_full_sweep() -> None:
    full = load_sweep(SWEEPS / "cheetah_trpo_zoo.yaml").configs
    piece = load_sweep(SWEEPS / "cheetah_trpo_zoo_preset.yaml").configs
    zoo = {c.run_id() for c in full if c.learner.normalize_rewards}
    assert {c.run_id() for c in piece} == zoo and len(zoo) == 3


def test_figure_5_pieces_make_three_seeds_of_every_planner_and_trpo() -> None:
    pieces = _pieces("fig5_multiseed")
    assert len(pieces) == 3
    configs = [config for piece in pieces for config in piece.configs]
    assert len({config.run_id() for config in configs}) == len(configs) == 12
    assert Counter(_label(c) for c in configs) == {
        "rs-planner": 3,
        "eff-planner/pool": 3,
        "eff-planner/fresh": 3,
        "trpo": 3,
    }
    assert {config.experiment for config in configs} == {"fig5"}
    for piece, seed in zip(pieces, range(3), strict=True):
        assert {config.seed for config in piece.configs} == {seed}
    planners = [c for c in configs if c.method != "trpo"]
    assert {(c.teacher.epochs, c.teacher.pretrain_samples) for c in planners} == {(30, None)}
    # TRPO from scratch gets the planners' real samples: 50,000 random + 30 x 512.
    trpo = [c for c in configs if c.method == "trpo"]
    assert {c.learner.timesteps for c in trpo} == {50_000 + 30 * 512}
    # sweeps/fig5.yaml's 9 runs are among them (same run ids): nothing is run twice.
    paper = {config.run_id() for config in load_sweep(SWEEPS / "fig5.yaml").configs}
    assert len(paper) == 9 and paper <= {config.run_id() for config in configs}


def test_figure_9_pieces_make_three_seeds_of_every_learner() -> None:
    pieces = _pieces("fig9_multiseed")
    assert len(pieces) == 3
    configs = [config for piece in pieces for config in piece.configs]
    assert len({config.run_id() for config in configs}) == len(configs) == 9
    assert Counter(c.method for c in configs) == {"trpo": 3, "mbmf": 3, "mbtrpo": 3}
    assert {config.experiment for config in configs} == {"cheetah-fig9"}
    assert all(config.learner.timesteps >= 300_000 for config in configs)
    # TRPO from scratch starts with the clone's std (the default), as the issue asks.
    assert all(c.learner.log_std_init == c.transfer.log_std for c in configs)
    teachers = [c for c in configs if c.method != "trpo"]
    assert {(c.teacher.epochs, c.transfer.samples) for c in teachers} == {(100, 100_000)}


def test_figure_9_ten_seed_files_make_seeds_0_to_9_of_every_learner_once() -> None:
    files = [load_sweep(path) for path in sorted(SWEEPS.glob("fig9_10seeds_seeds*.yaml"))]
    configs = [config for sweep in files for config in sweep.configs]
    assert len({config.run_id() for config in configs}) == len(configs) == 30
    assert Counter((c.method, c.seed) for c in configs) == {
        (method, seed): 1 for method in ("mbmf", "mbtrpo", "trpo") for seed in range(10)
    }
    assert {(c.experiment, c.learner.eval_timing) for c in configs} == {
        ("cheetah-fig9-10", "after-update")
    }


def test_the_transfer_budget_reading_moves_only_the_teachers_epochs() -> None:
    reading = load_sweep(SWEEPS / "fig9_budget100k.yaml").configs
    ten = {
        c.run_id(): c
        for p in SWEEPS.glob("fig9_10seeds_seeds*.yaml")
        for c in load_sweep(p).configs
    }
    assert Counter(c.method for c in reading) == {"mbmf": 3, "mbtrpo": 3, "trpo": 3}
    for config in reading:
        if config.method == "trpo":  # no teacher: the ten-seed study's own runs
            assert config.run_id() in ten
            continue
        # 196 epochs of 512: 100,352 planner samples, the paper's 100,000 of them transferred.
        assert (config.teacher.epochs, config.transfer.samples) == (196, 100_000)
        same = config.model_copy(
            update={"teacher": config.teacher.model_copy(update={"epochs": 100})}
        )
        assert same.run_id() in ten


def test_the_paper_budget_transfer_files_make_seeds_0_to_9_of_every_variant_once() -> None:
    # sweeps/fig9_transfer_seed{0..9}.yaml (one seed each: the paper's BC, DAgger as Nagabandi,
    # top-k labels, both; on MB-TRPO's and MB-MF's teachers) and the two TRPO files.
    paths = sorted(SWEEPS.glob("fig9_transfer_*.yaml"))
    configs = [config for path in paths for config in load_sweep(path).configs]
    assert len({config.run_id() for config in configs}) == len(configs) == 8 * 10 + 10
    variant = Counter(
        (c.method, c.model_copy(update={"seed": 0}).run_id()) for c in configs
    )  # one variant: every setting but the seed
    assert Counter(method for method, _ in variant) == {"mbtrpo": 4, "mbmf": 4, "trpo": 1}
    assert set(variant.values()) == {10}
    assert sorted(c.seed for c in configs if c.method == "trpo") == list(range(10))
    for seed in range(10):
        in_file = load_sweep(SWEEPS / f"fig9_transfer_seed{seed}.yaml").configs
        assert {c.seed for c in in_file} == {seed} and len(in_file) == 8
    learners = [c for c in configs if c.method != "trpo"]
    assert {(c.teacher.epochs, c.transfer.samples) for c in learners} == {(196, 100_000)}
    assert {c.experiment for c in configs} == {"cheetah-fig9-transfer"}


def test_the_flip_penalty_files_are_the_paper_budget_files_with_the_penalty() -> None:
    # sweeps/cheetah_flip_penalty_seed{0,1}.yaml: the runs of fig9_transfer_seed{0,1}.yaml and
    # that seed's TRPO, every one with task_options flip_penalty 10, in their own experiment.
    for seed in (0, 1):
        penalised = load_sweep(SWEEPS / f"cheetah_flip_penalty_seed{seed}.yaml").configs
        plain = load_sweep(SWEEPS / f"fig9_transfer_seed{seed}.yaml").configs
        assert {(c.experiment, json.dumps(c.task_options)) for c in penalised} == {
            ("cheetah-flip-penalty", '{"flip_penalty": 10.0}')
        }
        undone = [
            c.model_copy(update={"task_options": {}, "experiment": "cheetah-fig9-transfer"})
            for c in penalised
        ]
        trpo = load_sweep(SWEEPS / "fig9_transfer_trpo.yaml").configs
        assert {c.run_id() for c in undone} == {c.run_id() for c in plain} | {
            c.run_id() for c in trpo if c.seed == seed
        }
        assert len(penalised) == len(plain) + 1 == 9


def test_the_fresh_statistics_file_shares_the_paper_budget_teachers() -> None:
    # sweeps/fig9_fresh_statistics.yaml: the BC and top-k runs of fig9_transfer_seed{3..9}.yaml
    # with TRPO's normaliser started fresh, on the same shared teachers.
    from mbtrpo.run.teachers import shared_teacher_id

    fresh = load_sweep(SWEEPS / "fig9_fresh_statistics.yaml").configs
    paper = [
        c
        for seed in range(3, 10)
        for c in load_sweep(SWEEPS / f"fig9_transfer_seed{seed}.yaml").configs
    ]
    assert len(fresh) == 4 * 7 and {c.transfer.observation_statistics for c in fresh} == {"fresh"}
    undone = [
        c.model_copy(
            update={"transfer": c.transfer.model_copy(update={"observation_statistics": "teacher"})}
        )
        for c in fresh
    ]
    assert {c.run_id() for c in undone} <= {c.run_id() for c in paper}
    assert {shared_teacher_id(c) for c in fresh} <= {shared_teacher_id(c) for c in paper}
