"""The data behind the README's numbers is shipped, and regenerates them."""

import json
import math
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pandas as pd
import pytest

from mbtrpo.cli import main
from mbtrpo.config.building import build_config, read_config_file
from mbtrpo.results.store import ResultStore
from mbtrpo.sweep.files import load_sweep

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "data"
SWEEPS = REPO / "sweeps"

README_READINGS = [
    # (claim, reading, cell of readings.md of data/readings-10) as quoted in the README and
    # docs/findings/readings.md
    ("The effective-action planner reaches the goal more often and in fewer steps", "default",
     "20.0 [16.8, 23.2] supported; P(better) 1.00"),
    ("The effective-action planner collides less", "fresh re-planning",
     "0.52 [0.02, 1.03] undecided (12 seeds needed); P(better) 0.00"),
    ("MB-TRPO has a jumpstart over TRPO (pothole)", "default",
     "-3162.4 [-5825.7, -499.1] undecided (27 seeds needed); P(better) 0.00"),
    ("MB-TRPO has a jumpstart over TRPO (pothole)", "layout offset",
     "-129.1 [-463.9, 205.6] undecided (> 100 seeds needed); P(better) 0.50"),
    ("MB-TRPO has better asymptotic performance than TRPO (pothole)", "default",
     "27.6 [-0.9, 56.2] undecided (39 seeds needed); P(better) 0.71"),
    ("MB-TRPO has better asymptotic performance than TRPO (pothole)", "layout wall",
     "33.2 [28.3, 38.0] supported; P(better) 0.99"),
    ("MB-TRPO reaches the threshold sooner than TRPO (pothole)", "layout offset",
     "-51272.0 supported"),
    ("The effective-action planner reaches the goal more often and in fewer steps", "reward timed",
     "33.3 [30.2, 36.5] supported; P(better) 1.00"),
    ("The effective-action planner collides less", "layout wall",
     "0.08 [-0.00, 0.16] undecided (14 seeds needed); P(better) 0.06"),
    ("MB-TRPO has better asymptotic performance than TRPO (pothole)",
     "reward timed, fresh re-planning", "187.3 [169.9, 204.6] supported; P(better) 0.91"),
    ("MB-TRPO has a jumpstart over TRPO (pothole)", "reward timed, fresh re-planning",
     "-2301.8 [-3232.8, -1370.8] undecided (12 seeds needed); P(better) 0.00"),
]  # fmt: skip


def test_the_replanning_readings_regenerate_the_readme_numbers(capsys) -> None:
    assert main(["check", str(DATA / "readings")]) == 0
    capsys.readouterr()
    assert main(["summary", str(DATA / "readings")]) == 0
    printed = capsys.readouterr().out
    # goals per run, goals (all runs), steps to goal:
    # docs/findings/readings.md "What depends on the choices ..."
    assert "| rs-planner | 3 | 30 | 110.3 ± 1.2 | 331 | 138.4 ± 14.4 |" in printed
    assert "| eff-planner | 3 | 30 | 130.3 ± 1.5 | 391 | 117.4 ± 10.4 |" in printed
    assert (
        "| eff-planner (fresh re-planning) | 3 | 30 | 151.3 ± 0.6 | 454 | 100.9 ± 6.4 |" in printed
    )


def _report(store: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``mbtrpo report data/STORE`` into a fresh folder; returns the folder."""
    out = tmp_path_factory.mktemp(f"{store}-report")
    assert main(["report", str(DATA / store), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def readings_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _report("readings", tmp_path_factory)


def test_the_shipped_runs_regenerate_the_readme_table1(readings_report: Path) -> None:
    # docs/findings/table1.md "Planner comparison (Table I setting)", the report's Table I.
    table = (readings_report / "table1.md").read_text()
    assert (
        "| goals reached per run (mean over seeds) | 110.3 [109.0, 111.0] | 130.3 [129.0, 132.0] "
        "| 1.18 [1.15, 1.21] | 63 | 129 | 2.05 |" in table
    )
    assert (
        "| steps to goal, mean over goal-reaching episodes | 138.4 [137.2, 139.8] "
        "| 117.4 [116.2, 118.5] | 0.85 [0.84, 0.86] | 234 | 114 | 0.49 |" in table
    )


def test_the_shipped_readings_regenerate_table1_under_each_reading(readings_report: Path) -> None:
    # docs/findings/table1.md "Table I under each reading, beside the paper's": its table is
    # the report's table1_readings.md, row for row.
    doc = (REPO / "docs" / "findings" / "table1.md").read_text()
    section = doc.split("## Table I under each reading, beside the paper's")[1].split("\n## ")[0]
    quoted = [line for line in section.splitlines() if line.startswith("| ")]
    regenerated = (readings_report / "table1_readings.md").read_text()
    made = [line for line in regenerated.splitlines() if line.startswith("| ")]
    assert quoted == made
    assert quoted[-1] == "| paper (Table I) |  | 63 | 129 | 2.05 | 234 | 114 | 0.49 |"
    # The README's Table I bullet: the combined reading and the defaults beside the paper's.
    numbers = pd.read_csv(readings_report / "table1_readings.csv").set_index("reading")
    readme = (REPO / "README.md").read_text()
    for reading, label in (
        ("reward timed, fresh re-planning", "ours, timed reward + fresh re-planning"),
        ("default", "ours, defaults"),
    ):
        row = numbers.loc[reading]
        cells = [f"{row['goals_rs']:.1f}", f"{row['goals_eff']:.1f}", f"{row['goals_ratio']:.2f}"]
        cells += [f"{row['steps_rs']:.1f}", f"{row['steps_eff']:.1f}", f"{row['steps_ratio']:.2f}"]
        assert f"| {label} | {' | '.join(cells)} |" in readme, reading


@pytest.fixture(scope="module")
def readings_10_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _report("readings-10", tmp_path_factory)


def test_the_shipped_readings_regenerate_the_readme_verdicts(readings_10_report: Path) -> None:
    # The README's bullet and docs/findings/readings.md, from data/readings-10's readings.md
    # (the planners' 3 seeds of data/readings, the learners' 10 under the corrected evaluation).
    readings = pd.read_csv(readings_10_report / "readings.csv").set_index("claim (paper)")
    for claim, reading, cell in README_READINGS:
        assert readings.loc[claim, reading] == cell, (claim, reading)
    # docs/findings/readings.md shows the regenerated table row for row.
    regenerated = [
        line
        for line in (readings_10_report / "readings.md").read_text().splitlines()
        if line.startswith("|")
    ]
    page = (REPO / "docs" / "findings" / "readings.md").read_text().splitlines()
    start = page.index(regenerated[0])
    assert page[start : start + len(regenerated)] == regenerated


def test_data_readings_10_holds_both_ten_seed_sweeps_and_the_planners() -> None:
    runs = ResultStore(DATA / "readings-10").read("runs")
    for name in ("readings_learners_10_a.yaml", "readings_learners_10_b.yaml"):
        wanted = {config.run_id() for config in load_sweep(SWEEPS / name).configs}
        assert wanted <= set(runs["run_id"]), name
    planners = ResultStore(DATA / "readings").read("runs")
    planners = planners[planners["method"].isin(["rs-planner", "eff-planner"])]
    assert set(planners["run_id"]) <= set(runs["run_id"])


def test_the_rendered_episode_comes_from_a_shipped_run(capsys) -> None:
    run_id = "86a1d7e53a80c051"
    argv = ["evaluate", str(DATA / "pothole-episode"), run_id, "--seed", "0", "--episodes", "3"]
    assert main(argv) == 0  # as docs/tracking.md runs it
    assert "return 54.9 ± 0.4 over 3 episodes" in capsys.readouterr().out


def test_a_shipped_figure_9_policy_plays_its_last_curve_point(capsys) -> None:
    # data/cheetah-fig9-10 keeps MB-TRPO seed 0's artefacts (issue 28): evaluated with the
    # learner's evaluation seeds (10,000 + the run's seed, 5 episodes), its saved policy gives
    # the run's last curve point, 4726.0 (one of the five episodes falls, 2110.1).
    run_id = "35c018f0ec17ae10"
    store = DATA / "cheetah-fig9-10"
    curve = pd.read_parquet(store / "curves" / "task=halfcheetah" / "method=mbtrpo")
    last = curve[curve["run_id"] == run_id].dropna(subset=["eval_return_mean"]).iloc[-1]
    assert last["learner_samples"] == 301_056
    assert f"{last['eval_return_mean']:.1f}" == "4726.0"
    argv = ["evaluate", str(store), run_id]  # its defaults: those seeds and episodes
    assert main(argv) == 0
    assert "return 4726.0 ± 1465.0 over 5 episodes from reset seed 10000" in capsys.readouterr().out
    assert f"{last['eval_stochastic_return_mean']:.1f}" == "4183.4"
    assert main([*argv, "--stochastic"]) == 0
    assert "return 4183.4 ± 1867.2 over 5 episodes" in capsys.readouterr().out


TEN_SEED_FIG9_FILES = [f"fig9_10seeds_seeds{n}-{n + 1}.yaml" for n in range(0, 10, 2)]


def _ten_seed_fig9_configs() -> dict:
    """Run id -> configuration of every run of the five ten-seed Figure 9 files."""
    return {
        c.run_id(): c for name in TEN_SEED_FIG9_FILES for c in load_sweep(SWEEPS / name).configs
    }


FIG9_ROWS = [
    # (row of the Figure 9 claim tables in README.md and docs/findings/halfcheetah.md, the claim
    # of claims.csv: "MB-TRPO ... (halfcheetah)" with "{}" for the other method)
    ("jumpstart (first evaluation)", "has a jumpstart over {}"),
    ("sooner to the threshold (real samples)", "reaches the threshold sooner than {}"),
    (
        "sooner to the threshold (the learner's own TRPO steps)",
        "reaches the threshold sooner than {}, on the learner's own steps",
    ),
    ("asymptote (median of the last 3 evaluations)", "has better asymptotic performance than {}"),
    (
        "asymptote at equal real samples",
        "has better asymptotic performance than {}, at equal real samples",
    ),
]


def _fig9_cell(claims: pd.DataFrame, where: str, claim: str) -> str:
    """One claims.csv row as the Figure 9 claim tables write it: effect, verdict, and either
    the adjusted p that decided it or the seeds per group 80% power would need."""
    row = claims[(claims["where"] == where) & (claims["claim (paper)"] == claim)].iloc[0]
    effect, verdict = row["effect [95% CI]"], row["verdict"]
    if verdict == "undecided":
        needed = row["seeds needed (80% power)"]
        return (
            f"{effect}, undecided ({needed} needed)"
            if isinstance(needed, str)
            else (f"{effect}, undecided")
        )
    if verdict == "equivalent":
        return f"{effect}, **equivalent** (equivalence p = {row['p equivalence (Holm)']})"
    within = ", within ±250: too small to matter" if "but within" in row["why"] else ""
    return f"{effect}, **{verdict}** (adjusted p = {row['p (Holm)']}){within}"


def _fig9_rows(claims: pd.DataFrame, where: str, suffix: str = "") -> list[str]:
    """The claim table's rows (MB-TRPO against TRPO, against MB-MF) for one protocol."""
    rows = []
    for name, claim in FIG9_ROWS:
        cells = [
            _fig9_cell(claims, where, f"MB-TRPO {claim.format(other)} (halfcheetah)")
            for other in ("TRPO", "MB-MF")
        ]
        rows.append(f"| {name}{suffix} | {cells[0]} | {cells[1]} |")
    return rows


@pytest.fixture(scope="module")
def fig9_10_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _report("cheetah-fig9-10", tmp_path_factory)


def test_the_ten_seed_figure_9_store_holds_ten_seeds_per_method(capsys) -> None:
    # Issue 28: seeds 0-9 of each method, every run finished under the corrected evaluation;
    # besides them only runs of the transfer-budget reading (sweeps/fig9_budget100k.yaml).
    ten = _ten_seed_fig9_configs()
    budget = {c.run_id() for c in load_sweep(SWEEPS / "fig9_budget100k.yaml").configs}
    runs = ResultStore(DATA / "cheetah-fig9-10").read("runs")
    assert set(ten) <= set(runs["run_id"]) <= set(ten) | budget
    assert (runs["status"] == "ok").all()
    assert {c.learner.eval_timing for c in ten.values()} == {"after-update"}
    seeds = Counter(ten[run_id].method for run_id in runs["run_id"] if run_id in ten)
    assert seeds == {"mbmf": 10, "mbtrpo": 10, "trpo": 10}
    # MB-TRPO seed 4, one of the two learners that settle near 2000, ships with its policy.
    kept = DATA / "cheetah-fig9-10" / "artifacts" / "task=halfcheetah" / "method=mbtrpo"
    assert sorted(path.name for path in kept.iterdir()) == ["35c018f0ec17ae10", "f4cbda829d5b2fa0"]
    assert main(["evaluate", str(DATA / "cheetah-fig9-10"), "f4cbda829d5b2fa0"]) == 0
    assert "return 1984.7 ± 360.6 over 5 episodes from reset seed 10004" in capsys.readouterr().out


def test_the_ten_seed_figure_9_regenerates_the_readme_figure9(fig9_10_report: Path) -> None:
    # README "HalfCheetah, Figure 9" and docs/findings/halfcheetah.md "Figure 9 on HalfCheetah":
    # the claim tables, the report's numbers and the figure come from `mbtrpo report`.
    readme = (REPO / "README.md").read_text()
    findings = (REPO / "docs" / "findings" / "halfcheetah.md").read_text()
    claims = pd.read_csv(fig9_10_report / "claims.csv")
    for row in _fig9_rows(claims, "Fig. 9"):
        assert row in readme and row in findings
    for row in _fig9_rows(claims, "Fig. 9, stochastic evaluation", ", stochastic evaluation"):
        assert row in findings
    assert (claims.loc[claims["where"].str.startswith("Fig. 9"), "n"] == "10 vs 10").all()
    report = (fig9_10_report / "report.md").read_text()
    numbers = report.split("### Fig. 9 in numbers (halfcheetah)")[1].split("Probability of")[0]
    table = [
        line
        for line in numbers.splitlines()
        if line.startswith("| MB-") or line.startswith("| TRPO")
    ]
    assert len(table) == 3 and all(line in findings for line in table)
    improvement = report.split("Probability of improvement of the final return")[1].split("Taylor")[
        0
    ]
    chances = [
        line.split(" | ")[1] for line in improvement.splitlines() if line.startswith("| MB-")
    ]
    assert len(chances) == 2 and all(chance in findings for chance in chances)
    assert (fig9_10_report / "fig9.png").stat().st_size > 0
    # Pinned, so that a change in the statistics shows here as well as in the docs.
    asymptote = "MB-TRPO has better asymptotic performance than TRPO (halfcheetah)"
    assert _fig9_cell(claims, "Fig. 9", asymptote) == (
        "162.3 [-422.1, 746.7], undecided (> 100 seeds needed)"
    )


def test_the_ten_seed_figure_9_ranges_the_docs_give_are_the_stores() -> None:
    # README and docs/findings/halfcheetah.md give ranges of the ten-seed runs' last evaluations
    # and of their evaluations at 40,960 TRPO steps; a run shipped later must not leave them stale.
    store = ResultStore(DATA / "cheetah-fig9-10")
    ten = set(_ten_seed_fig9_configs())
    runs = store.read("runs").set_index("run_id").loc[sorted(ten)]  # not the budget reading's
    curves = store.read("curves").dropna(subset=["eval_return_mean"])
    curves = curves[curves["run_id"].isin(ten)]
    curves = curves.assign(method=curves["run_id"].map(runs["method"]))
    last = curves.sort_values("learner_samples").groupby("run_id").tail(1)
    others = last[last["method"] != "mbtrpo"]["eval_return_mean"]
    said = f"ends between {math.floor(others.min())} and {math.ceil(others.max())}"
    readme = " ".join((REPO / "README.md").read_text().split())
    findings = " ".join((REPO / "docs" / "findings" / "halfcheetah.md").read_text().split())
    assert said in readme and said in findings
    high = last[(last["method"] == "mbtrpo") & (last["eval_return_mean"] > 3000)]
    assert f"end at {high['eval_return_mean'].min():.1f}–{high['eval_return_mean'].max():.1f}" in (
        findings
    )
    early = curves[curves["learner_samples"] == 40960].set_index("run_id")["eval_return_mean"]
    seed4 = early.pop("f4cbda829d5b2fa0")
    assert f"{seed4:.1f}" == "-13.7"
    assert (
        f"every other learner ({len(early)} runs) had {round(early.min())}–{round(early.max())}"
        in findings
    )


def test_data_readings_holds_every_run_of_the_readings_sweep() -> None:
    sweep = load_sweep(REPO / "sweeps" / "readings.yaml")
    runs = ResultStore(DATA / "readings").read("runs")
    finished = set(runs.loc[runs["status"] == "ok", "run_id"])
    assert len(sweep.configs) == 66
    assert {config.run_id() for config in sweep.configs} <= finished


@pytest.fixture(scope="module")
def table1_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _report("table1", tmp_path_factory)


def test_the_shipped_table1_sweep_regenerates_the_readme_checklist(table1_report: Path) -> None:
    # docs/findings/table1.md "The report: Table I and Figures 4, 6 and 7": the claims checklist.
    claims = pd.read_csv(table1_report / "claims.csv").set_index("claim (paper)")
    effect = claims["effect [95% CI]"]
    assert effect["Aggregation (D_rand ∪ D_RL) beats fine-tuning on D_RL alone"] == (
        "-8.8 [-30.8, 13.1]"
    )
    assert effect["Our planner starts better than TRPO (pothole)"] == "3992.9 [-3121.0, 11106.8]"
    assert effect["Our planner learns faster than TRPO (pothole)"] == "2630.0 [-1033.6, 6293.7]"
    verdict = claims["verdict"]
    assert (
        verdict["The effective-action planner reaches the goal more often and in fewer steps"]
        == "supported"
    )
    assert verdict["Our planner learns faster than random shooting (pothole)"] == "undecided"
    assert claims.loc["Our planner learns faster than random shooting (pothole)", "p (Holm)"] == "1"
    report = (table1_report / "report.md").read_text()
    assert "How verdicts are decided" in report and "Holm–Bonferroni" in report
    assert (
        "| 110.3 [109.0, 111.0] | 130.3 [129.0, 132.0] |"
        in (table1_report / "table1.md").read_text()
    )


def _transfer_metrics(store: str, baseline: str) -> str:
    script = REPO / "analysis" / "transfer_metrics_table.py"
    done = subprocess.run(
        [sys.executable, str(script), str(DATA / store), "--baseline", baseline],
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stdout


def test_the_shipped_fig8_small_runs_regenerate_the_readme_transfer_metrics() -> None:
    # docs/findings/pothole-transfer.md "Transfer comparison on Pothole": MB-TRPO (no critic
    # pre-training) against TRPO from scratch with log std 0 (jumpstart, asymptote, ...), then
    # the clone's std.
    against_std_0 = _transfer_metrics("fig8-small", "trpo (log std 0)")
    assert "| mbtrpo | 3 | -3213.0 ± 1249.8 | 54.0 ± 1.0 | 15.0 ± 1.8 | -293.5 ± 131.7 |" in (
        against_std_0
    )
    assert "| mbmf (critic pre-training) | 3 | -5013.0 ± 4973.4 | 21.6 ± 28.8 |" in against_std_0
    against_clone_std = _transfer_metrics("fig8-small", "trpo")
    assert "| 17.5 ± 1.4 | -136.5 ± 91.7 |" in against_clone_std


def test_the_shipped_int8_runs_regenerate_the_readme_int8_columns(capsys) -> None:
    # docs/findings/table1.md "The same 9 planner runs, float32 and int8 planning".
    assert main(["summary", str(DATA / "table1-int8")]) == 0
    printed = capsys.readouterr().out
    assert "| rs-planner | 3 | 30 | 111.3 ± 0.6 | 334 | 137.4 ± 14.1 |" in printed
    assert "| eff-planner | 3 | 30 | 131.0 ± 1.0 | 393 | 117.1 ± 10.3 |" in printed
    assert "| eff-planner (no aggregation) | 3 | 30 | 129.7 ± 0.6 | 389 | 117.8 ± 10.7 |" in printed


def test_the_shipped_vectorised_runs_regenerate_the_readme_asymptotes() -> None:
    # docs/findings/pothole-transfer.md "Vectorised environments for the learner": 8 envs x 256
    # steps, both asymptotes.
    table = _transfer_metrics("fig8-small-vec", "trpo")
    assert "| mbtrpo | 3 |" in table and "| 9.7 ± 14.5 | -12979.9 ± 21997.5 |" in table


def test_the_shipped_halfcheetah_runs_regenerate_the_readme_returns(capsys) -> None:
    # docs/findings/halfcheetah.md "HalfCheetah end to end (reduced budget)": each run's final
    # evaluation return.
    assert main(["summary", str(DATA / "halfcheetah-small")]) == 0
    lines = capsys.readouterr().out.splitlines()
    final = {
        line.split(" | ")[2]: line.split(" | ")[10] for line in lines if "halfcheetah |" in line
    }
    assert final == {"mbtrpo": "1058.9", "trpo": "1934.7", "trpo (log std 0)": "-171.0"}


def _assert_holds_exactly(store: str, sweep_files: list[str]) -> None:
    """The shipped store holds exactly the sweep files' runs, every one finished."""
    ids = {c.run_id() for name in sweep_files for c in load_sweep(SWEEPS / name).configs}
    runs = ResultStore(DATA / store).read("runs")
    assert ids == set(runs["run_id"]) and (runs["status"] == "ok").all()


def _summary_column(store: str, column: int, capsys: pytest.CaptureFixture[str]) -> dict[str, str]:
    """``mbtrpo summary`` of a shipped HalfCheetah store: variant -> the cell of ``column``."""
    assert main(["summary", str(DATA / store)]) == 0
    lines = capsys.readouterr().out.splitlines()
    return {
        line.split(" | ")[2]: line.split(" | ")[column] for line in lines if "halfcheetah |" in line
    }


def test_the_shipped_zoo_preset_runs_regenerate_the_readme_comparison(capsys) -> None:
    # docs/findings/halfcheetah.md "The TRPO baseline against rl-baselines3-zoo": 3 seeds x 1M
    # steps, zoo preset and our defaults.
    _assert_holds_exactly("cheetah-trpo-zoo", ["cheetah_trpo_zoo.yaml"])
    assert _summary_column("cheetah-trpo-zoo", 10, capsys) == {
        "trpo": "7017.2 ± 562.1",
        "trpo (zoo-halfcheetah)": "4581.8 ± 1484.7",
    }


def test_the_three_seed_figure_9_store_regenerates_its_section(
    tmp_path_factory: pytest.TempPathFactory, capsys
) -> None:
    # docs/findings/halfcheetah.md "Figure 9 at 3 seeds under the earlier evaluation": 3 seeds of
    # each method, the figure, the claims' cells (superseded by the ten agents, kept labelled).
    _assert_holds_exactly("cheetah-fig9", [f"fig9_multiseed_seed{n}.yaml" for n in range(3)])
    assert _summary_column("cheetah-fig9", 10, capsys) == {
        "mbmf": "5275.1 ± 527.2",
        "mbtrpo": "5451.1 ± 414.3",
        "trpo": "4959.3 ± 374.1",
    }
    out = _report("cheetah-fig9", tmp_path_factory)
    assert (out / "fig9.png").stat().st_size > 0
    claims = pd.read_csv(out / "claims.csv")
    cells = {
        (row["where"], row["claim (paper)"]): f"{row['effect [95% CI]']} {row['verdict']}"
        for _, row in claims.iterrows()
    }
    where, stochastic = "Fig. 9", "Fig. 9, stochastic evaluation"
    trpo, mbmf = "TRPO (halfcheetah)", "MB-MF (halfcheetah)"
    assert cells[where, f"MB-TRPO has a jumpstart over {trpo}"] == ("-18.9 [-39.2, 1.5] equivalent")
    assert cells[where, f"MB-TRPO reaches the threshold sooner than {trpo}"] == (
        "61200.0 undecided"
    )
    assert cells[where, f"MB-TRPO has better asymptotic performance than {trpo}"] == (
        "506.6 [-425.4, 1438.6] undecided"
    )
    equal = "MB-TRPO has better asymptotic performance than {}, at equal real samples (halfcheetah)"
    assert cells[where, equal.format("TRPO")] == "-350.0 [-1233.0, 532.9] undecided"
    assert cells[where, equal.format("MB-MF")] == "176.0 [-922.9, 1275.0] undecided"
    assert cells[where, f"MB-TRPO has a jumpstart over {mbmf}"] == "-10.2 [-28.6, 8.2] equivalent"
    assert cells[stochastic, f"MB-TRPO has a jumpstart over {trpo}"] == (
        "168.7 [61.5, 276.0] undecided"
    )
    needed = claims.set_index(["where", "claim (paper)"])["seeds needed (80% power)"]
    assert needed[where, f"MB-TRPO has better asymptotic performance than {trpo}"] == "25 seeds"


def test_the_shipped_fig5_runs_regenerate_the_readme_figure5(
    tmp_path_factory: pytest.TempPathFactory, capsys
) -> None:
    # docs/findings/halfcheetah.md "Figure 5 on HalfCheetah": the three pieces' runs, the summary,
    # figure, claims.
    _assert_holds_exactly("cheetah-fig5", [f"fig5_multiseed_seed{n}.yaml" for n in range(3)])
    assert _summary_column("cheetah-fig5", 9, capsys) == {
        "eff-planner": "135.8 ± 20.8",
        "eff-planner (fresh re-planning)": "120.5 ± 10.9",
        "rs-planner": "169.3 ± 34.7",
        "trpo": "–",
    }
    out = _report("cheetah-fig5", tmp_path_factory)
    assert (out / "fig5.png").stat().st_size > 0
    claims = pd.read_csv(out / "claims.csv")
    cells = {
        row["claim (paper)"]: f"{row['effect [95% CI]']} {row['verdict']}"
        for _, row in claims.iterrows()
        if row["where"] == "Fig. 5"
    }
    where = "(halfcheetah)"
    assert cells[f"Our planner starts better than random shooting {where}"] == (
        "-31.3 [-167.9, 105.4] undecided"
    )
    assert cells[f"Our planner starts better than TRPO {where}"] == "147.4 [53.4, 241.5] undecided"
    assert cells[f"Our planner learns faster than random shooting {where}"] == (
        "-33.5 [-104.5, 37.5] undecided"
    )
    assert cells[f"Our planner learns faster than TRPO {where}"] == "-7.1 [-112.5, 98.3] undecided"
    readings = (out / "readings.md").read_text()
    fresh = [line for line in readings.splitlines() if "than random shooting (halfcheetah)" in line]
    assert any("-48.9 [-126.5, 28.8] undecided (11 seeds needed)" in line for line in fresh), fresh
    by_trpo = [line for line in readings.splitlines() if "better than TRPO (halfcheetah)" in line]
    assert by_trpo and "147.4 [53.4, 241.5] undecided (5 seeds needed)" in by_trpo[0]


def test_the_shipped_search_gives_the_readme_best_constants() -> None:
    # docs/sweeps.md "Searching constants": 12 trials; the best two tie at 33 goals, both with
    # H = 4; every trial with H >= 18 was stopped early (fewer reports than the 6 epochs + 1).
    trials = pd.read_parquet(DATA / "tune-planner" / "trials.parquet")
    assert len(trials) == 12 and (trials["state"] == "TERMINATED").all()
    keys = ["initial_sequences", "added_sequences", "max_replans", "horizon"]
    columns = [f"effective_action.{key}" for key in keys]
    best = trials[trials["objective"] == trials["objective"].max()]
    assert best["objective"].tolist() == [33.0, 33.0]
    assert sorted(map(tuple, best[columns].to_numpy().tolist())) == [
        (58, 4, 42, 4),
        (109, 36, 4, 4),
    ]
    long_horizon = trials[trials["effective_action.horizon"] >= 18]
    assert len(long_horizon) == 3 and (long_horizon["training_iteration"] < 7).all()
    config = build_config(read_config_file(DATA / "tune-planner" / "best_config.yaml"))
    assert config.effective_action.horizon == 4


def test_the_shipped_fig8_10_runs_regenerate_the_readme_figure8_at_ten_seeds(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    # docs/findings/pothole-transfer.md "Figure 8 at ten seeds under the corrected evaluation":
    # seeds 0-9 of each of the five variants, 50 runs.
    runs = ResultStore(DATA / "fig8-10").read("runs")
    planned = {
        c.run_id(): c
        for name in ("fig8_10seeds_a.yaml", "fig8_10seeds_b.yaml")
        for c in load_sweep(SWEEPS / name).configs
    }
    assert set(runs["run_id"]) == set(planned) and (runs["status"] == "ok").all()
    assert {planned[r].learner.eval_timing for r in runs["run_id"]} == {"after-update"}
    out = _report("fig8-10", tmp_path_factory)
    claims = pd.read_csv(out / "claims.csv")
    cells = {
        (row["where"], row["claim (paper)"]): f"{row['effect [95% CI]']} {row['verdict']}"
        for _, row in claims.iterrows()
    }
    where, trpo = "Fig. 8", "TRPO (pothole)"
    assert cells[where, f"MB-TRPO has a jumpstart over {trpo}"] == (
        "-3162.4 [-5825.7, -499.1] undecided"
    )
    assert cells[where, f"MB-TRPO has better asymptotic performance than {trpo}"] == (
        "27.6 [-0.9, 56.2] undecided"
    )
    equal = "MB-TRPO has better asymptotic performance than TRPO, at equal real samples (pothole)"
    assert cells[where, equal] == "27.1 [-1.1, 55.3] undecided"
    curves = ResultStore(DATA / "fig8-10").read("curves")
    points = sorted(set(curves.loc[curves["stage"] == "learner", "learner_samples"]))
    assert points == [0, *range(10_240, 100_000, 10_240), 100_352]
    report = (out / "report.md").read_text()  # every variant against TRPO: the page's table
    for row in (  # the final evaluation (the second table's first cells)
        "| mbmf (critic pre-training) | 10 | 44.2 ± 16.7 | 34.0 [24.3, 43.6] supported"
        "; P(better) 0.85 |",
        "| mbtrpo | 10 | 37.1 ± 24.6 | 26.9 [-2.1, 55.9] undecided (33 seeds needed)"
        "; P(better) 0.70 |",
        "| mbtrpo (critic pre-training) | 10 | 48.4 ± 16.4 | 37.5 [33.2, 41.8] supported"
        "; P(better) 0.89 |",
        "| trpo (log std 0) | 10 | 15.5 ± 1.2 | -1.4 [-5.7, 2.9] undecided (> 100 seeds needed)"
        "; P(better) 0.34 |",
    ):
        assert row in report, row
    for cells in (  # the mean of the last 3 evaluations (the secondary endpoint; the IQM of
        # MB-TRPO with critic pre-training is not moved by its one dip of -19,450.5)
        "| 43.9 ± 16.9 | 34.4 [26.0, 42.8] supported; P(better) 0.84 |",
        "| 37.3 ± 24.3 | 27.6 [-1.0, 56.2] undecided (31 seeds needed); P(better) 0.71 |",
        "| -602.1 ± 2053.8 | 36.2 [28.2, 44.3] supported; P(better) 0.79 |",
        "| 15.2 ± 1.5 | -1.0 [-5.2, 3.1] undecided (> 100 seeds needed); P(better) 0.41 |",
    ):
        assert cells in report, cells


def test_the_shipped_transfer_search_gives_the_readme_best_setting() -> None:
    # README "Pothole: what the clone inherits": 24 trials over seeds 0-2 by the jumpstart; the
    # best is the return-weighted labels without DAgger, 162 epochs, 4,382 samples, 15.3; the
    # fifteen best trials all clone the weighted labels.
    trials = pd.read_parquet(DATA / "tune-transfer" / "trials.parquet")
    assert len(trials) == 24 and (trials["state"] == "TERMINATED").all()
    assert (trials["seeds_finite"] == 3).all()
    ranked = trials.sort_values("objective", ascending=False)
    best = ranked.iloc[0]
    assert (best["transfer.labels"], best["transfer.dagger_iterations"]) == ("weighted", 0)
    assert (best["transfer.epochs"], best["transfer.samples"]) == (162, 4382)
    assert round(float(best["objective"]), 1) == 15.3
    assert (ranked["transfer.labels"].iloc[:15] == "weighted").all()
    config = build_config(read_config_file(DATA / "tune-transfer" / "best_config.yaml"))
    assert config.transfer.labels == "weighted" and config.learner.timesteps == 0
    runs = ResultStore(DATA / "tune-transfer").read("runs")
    assert len(runs) == 24 * 3 + 3  # every trial's three seeds and the three teachers


def test_the_transfer_variants_store_regenerates_the_readme_inheritance(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    # README "What the clone inherits" and docs/findings/pothole-transfer.md: 117 runs; the
    # report's inheritance rows and each variant's Figure 8 jumpstart against TRPO.
    runs = ResultStore(DATA / "fig8-transfer").read("runs")
    planned = {
        c.run_id()
        for name in [
            *(f"fig8_transfer_seeds{s}.yaml" for s in ("0-1", "2-3", "4-5", "6-7", "8-9")),
            "fig8_mode_averaging.yaml",
            "fig8_tuned_transfer.yaml",
        ]
        for c in load_sweep(SWEEPS / name).configs
    }
    assert set(runs["run_id"]) == planned and len(planned) == 117
    out = _report("fig8-transfer", tmp_path_factory)
    report = (out / "report.md").read_text()
    for cells in (
        "| mbtrpo | 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 | -62.52 ± 42.31 | -100.21 ± 38.14 "
        "| 0.09 ± 0.01 |",
        "| mbmf | 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 | -67.08 ± 25.58 | -79.48 ± 13.46 | 0.06 ± 0.01 |",
        "| mbtrpo (labels top-k) | 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 | -143.91 ± 119.94 "
        "| -116.98 ± 45.55 | 0.25 ± 0.03 |",
        "| mbtrpo (labels weighted) | 3, 4, 5, 6, 7, 8, 9 | 0.28 ± 0.02 | -109.45 ± 35.79 "
        "| 0.35 ± 0.03 |",
        "| mbtrpo | clone | 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 | -3215.2 ± 2071.5 | -5306.7 ± 2099.6 "
        "| 32.7 ± 20.7 |",
        "| mbtrpo | 10 | -3215.2 ± 2071.5 | -3162.4 [-5825.7, -499.1] undecided "
        "(24 seeds needed); P(better) 0.00 |",
        "| mbtrpo (labels weighted) | 7 | 15.0 ± 0.8 | 14.5 [13.5, 15.5] supported"
        "; P(better) 1.00 |",
        "| 9.0 ± 6.9 | -7.0 [-14.9, 0.9] undecided (36 seeds needed); P(better) 0.20 |",
    ):
        assert cells in report, cells
    from analysis.mode_averaging import per_run

    arms = per_run(DATA / "fig8-transfer").groupby("arm")
    steps = arms["pothole_steps"].mean().round(1).to_dict()
    assert steps == {"all data": 32.7, "left only (+1)": 19.8, "right only (-1)": 25.1}
    assert arms["reached_goal"].sum().to_dict() == {
        "all data": 10,
        "left only (+1)": 10,
        "right only (-1)": 8,
    }


def test_the_shipped_planner_search_predates_pruning_as_the_docs_say() -> None:
    """docs/sweeps.md: data/tune-planner shows its ASHA-stopped trials as TERMINATED; the
    trials that ran all 6 epochs (7 reports) are its finished runs."""
    root = DATA / "tune-planner"
    trials = pd.read_parquet(root / "trials.parquet")
    assert "run_id" not in trials.columns and set(trials["state"]) == {"TERMINATED"}
    ran_to_the_end = trials["training_iteration"] == 7
    assert (len(trials), int(ran_to_the_end.sum())) == (12, 3)
    runs = ResultStore.open(root).read("runs")
    assert int((runs["status"] == "ok").sum()) == 3


def test_the_store_at_the_papers_transfer_budget_is_the_notes() -> None:
    # The issue notes' seed-0 table (sweeps/fig9_transfer_seed0.yaml, all 8 runs): each
    # variant's clone retention, fit and final learner return. Later seeds' files and the TRPO
    # file ship into the same store: every run is one of theirs, or one of data/cheetah-fig9-10's
    # ten TRPO runs (shipped beside them with --also: the same settings but the experiment).
    files = [*sorted(SWEEPS.glob("fig9_transfer_*.yaml")), SWEEPS / "fig9_fresh_statistics.yaml"]
    planned = {c.run_id() for f in files for c in load_sweep(f).configs}
    ten = ResultStore(DATA / "cheetah-fig9-10").read("runs")
    planned |= set(ten.loc[ten["method"] == "trpo", "run_id"])
    seed0 = {c.run_id() for c in load_sweep(SWEEPS / "fig9_transfer_seed0.yaml").configs}
    runs = ResultStore(DATA / "cheetah-fig9-transfer").read("runs")
    assert set(runs["run_id"]) <= planned and (runs["status"] == "ok").all()
    assert seed0 <= set(runs["run_id"]) and len(seed0) == 8
    curves = ResultStore(DATA / "cheetah-fig9-transfer").read("curves")
    clone = curves[curves["stage"] == "clone"].set_index("run_id")
    assert round(clone.loc["db914b09f21fce32", "explained_variance"], 3) == 0.355
    assert round(clone.loc["01dc7ac52ed5580b", "explained_variance"], 2) == 0.10
    assert (clone.loc[sorted(seed0), "retention"].abs() < 0.05).all()  # no seed-0 clone moves
    learner = curves[curves["stage"] == "learner"].sort_values("learner_samples")
    final = learner.groupby("run_id")["eval_return_mean"].last().round(1).to_dict()
    assert final["01dc7ac52ed5580b"] == 2040.5 and final["db914b09f21fce32"] == 4115.9
    # MB-MF on the shared random-shooting teacher: BC, DAgger, top-k, top-k + DAgger.
    assert final["9b9a010280f8d2d0"] == 1459.9 and final["da909294cf5fca66"] == 3191.5
    assert round(clone.loc["5b571fb501cdf79b", "explained_variance"], 2) == 0.43


def test_the_flip_check_and_the_warm_start_rows_are_the_findings() -> None:
    # docs/findings/halfcheetah.md "What turns the learners over": the effective-action teacher
    # of seed 0 for 20 epochs with and without flip_penalty 10, and the warm-start ablation.
    store = ResultStore(DATA / "cheetah-flip-check")
    runs = store.read("runs").set_index("run_id")
    episodes = store.read("episodes")
    teacher = episodes[episodes["stage"] == "teacher"]
    flipped = teacher["behaviour"].map(lambda text: json.loads(text)["flipped_fraction"] > 0.5)
    by_penalty = {}
    for run_id, group in teacher.groupby("run_id"):
        penalty = json.loads(runs.loc[run_id, "config"])["task_options"].get("flip_penalty", 0)
        by_penalty[penalty] = (int(flipped[group.index].sum()), group["episode_return"].mean())
    assert {k: (n, round(r, 1)) for k, (n, r) in by_penalty.items()} == {
        10.0: (1, 704.8),
        0: (10, 262.6),
    }
    rows = [json.loads(line) for line in (DATA / "cheetah-warm-start" / "rows.jsonl").open()]
    curves = ResultStore(DATA / "cheetah-fig9-transfer").read("curves")
    learner = curves[curves["stage"] == "learner"].sort_values("learner_samples")
    stored = learner.groupby("run_id")["eval_return_mean"].apply(list)
    (replayed,) = [row for row in rows if row["mode"] == "clone"]
    assert replayed["returns"] == stored[replayed["run_id"]]  # the script replays the run
    fresh = [row for row in rows if row["mode"] == "weights"]
    assert len(fresh) == 12 and all(r["final_return"] > stored[r["run_id"]][-1] for r in fresh)
    assert sum(r["gait"] == "upright" for r in fresh) == 11
    assert sum(r["final_return"] > 5613.9 for r in fresh) == 8  # above every TRPO from scratch
