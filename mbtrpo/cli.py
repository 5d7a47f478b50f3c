"""The ``mbtrpo`` command line.

    mbtrpo run --task pothole --method eff-planner [--seed N] [--epochs N] [--no-aggregation]
               [--out DIR] [--config FILE.yaml] [--set key=value ...] [--quiet]
               [--import MODULE_OR_FILE.py ...] [--tensorboard DIR]
    mbtrpo sweep FILE.yaml [--out DIR] [--address ADDR] [--resume] [--shared-storage]
                 [--executor auto|ray|processes] [--dry-run]
    mbtrpo tune FILE.yaml [--out DIR] [--address ADDR] [--resume] [--shared-storage]
    mbtrpo summary RESULTS_DIR
    mbtrpo check RESULTS_DIR [--repair]
    mbtrpo evaluate RESULTS_DIR RUN_ID [--episodes N] [--teacher] [--stochastic] [--seed N]
    mbtrpo render RESULTS_DIR RUN_ID --out FILE.gif [--teacher] [--stochastic] [--seed N]
    mbtrpo report RESULTS_DIR [--out DIR]

Bad input (an unknown flag, task, method or key, an invalid value, an unreadable config file, an
unusable results directory) prints one line naming the problem and exits with code 2, before
anything is written.

Every results directory (``--out`` of run, sweep and tune; RESULTS_DIR of summary, check,
evaluate, render and report) may also be an object-storage URI, ``s3://bucket/prefix`` or
``gs://bucket/prefix`` (:mod:`mbtrpo.storage`; credentials and endpoint from the environment).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from mbtrpo.config import (
    ConfigError,
    ExperimentConfig,
    build_config,
    parse_assignment,
    read_config_file,
)
from mbtrpo.method_table import METHODS

# The results modules (pyarrow, pandas) and the stages (torch) load inside the commands that
# use them, so that `mbtrpo --help` and bad-input errors come back at once.
if TYPE_CHECKING:
    from mbtrpo.learner import Evaluation
    from mbtrpo.teacher import EpochMetrics

EXIT_OK = 0
EXIT_RUN_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as the shell reports a Ctrl-C


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but errors are one line (no usage dump) and exit with code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    from mbtrpo import __version__

    parser = _OneLineParser(
        prog="mbtrpo",
        description="MB-TRPO: a model-based teacher (effective-action MPC on a learned model) "
        "transferred by behaviour cloning into a TRPO learner; experiments, sweeps and reports.",
    )
    parser.add_argument("--version", action="version", version=f"mbtrpo {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_OneLineParser)

    run = commands.add_parser("run", help="run one experiment and write its results")
    run.add_argument("--task", help="registered task name (default: pothole)")
    run.add_argument("--method", help=f"one of: {', '.join(METHODS)} (default: eff-planner)")
    run.add_argument("--seed", type=int, help="random seed (default: 0)")
    run.add_argument("--epochs", type=int, help="planning epochs of 512 steps (default: 30)")
    run.add_argument(
        "--no-aggregation",
        action="store_true",
        help="fine-tune the model on the planner's data only (the paper's ablation)",
    )
    run.add_argument(
        "--out", default="results", help="results directory or s3:// URI (default: results)"
    )
    run.add_argument("--config", metavar="FILE.yaml", help="YAML file of configuration values")
    run.add_argument(
        "--set",
        dest="assignments",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one value, e.g. --set effective_action.max_replans=10 (repeatable)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--force", action="store_true", help="run again even if this configuration is finished"
    )
    run.add_argument(
        "--tensorboard",
        metavar="DIR",
        help="log the teacher's epochs, the evaluations and sb3's updates for TensorBoard",
    )
    _add_import(run)

    sweep = commands.add_parser(
        "sweep", help="run a sweep file's experiments here in parallel, or on Ray"
    )
    sweep.add_argument("file", metavar="FILE.yaml", help="a sweep file (see sweeps/)")
    sweep.add_argument(
        "--out", help="results directory or s3:// URI (default: results/<sweep name>)"
    )
    sweep.add_argument(
        "--address",
        help="Ray cluster to join (default: RAY_ADDRESS, else this machine: see --executor)",
    )
    sweep.add_argument(
        "--resume", action="store_true", help="finish a sweep that was started before"
    )
    sweep.add_argument(
        "--dry-run",
        action="store_true",
        help="list the runs finished and to run, estimate their CPU time; run nothing",
    )
    sweep.add_argument(
        "--shared-storage",
        action="store_true",
        help="--out is a mount that every cluster node reaches",
    )
    sweep.add_argument(
        "--executor",
        choices=["auto", "ray", "processes"],
        default="auto",
        help="where trials run: worker processes on this machine (no Ray), or Ray Tune; "
        "auto (default): processes, unless the sweep needs Ray (--address or RAY_ADDRESS, "
        "tracking, gpus_per_trial)",
    )

    tune = commands.add_parser("tune", help="search constants with Ray Tune + Optuna (TPE)")
    tune.add_argument("file", metavar="FILE.yaml", help="a tune file (see sweeps/tune_*.yaml)")
    tune.add_argument(
        "--out", help="results directory or s3:// URI (default: results/<search name>)"
    )
    tune.add_argument("--address", help="Ray cluster to join (default: RAY_ADDRESS, else local)")
    tune.add_argument("--resume", action="store_true", help="continue an interrupted search")
    tune.add_argument(
        "--shared-storage",
        action="store_true",
        help="--out is a mount that every cluster node reaches",
    )

    from mbtrpo.report import add_arguments as add_report_arguments

    report = commands.add_parser("report", help="Table I, Figures 4-9 and the claims checklist")
    add_report_arguments(report)

    summary = commands.add_parser("summary", help="print a results directory at a glance")
    summary.add_argument("results", metavar="RESULTS_DIR", help="a directory written by run")

    evaluate = commands.add_parser("evaluate", help="re-evaluate a saved teacher or policy")
    _add_replay_arguments(evaluate)
    evaluate.add_argument("--episodes", type=int, default=5, help="episodes (default: 5)")

    render = commands.add_parser("render", help="render one episode of a saved run")
    _add_replay_arguments(render)
    render.add_argument("--out", required=True, metavar="FILE.gif|FILE.png", help="image file")

    check = commands.add_parser("check", help="list damaged and leftover files of a store")
    check.add_argument("results", metavar="RESULTS_DIR", help="a directory written by run")
    check.add_argument(
        "--repair",
        action="store_true",
        help="move damaged and leftover files into RESULTS_DIR/_quarantine (never deletes)",
    )
    return parser


def _add_import(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--import",
        dest="imports",
        action="append",
        default=[],
        metavar="MODULE_OR_FILE.py",
        help="import a module or .py file that registers tasks, e.g. examples/pendulum_task.py",
    )


def _add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", metavar="RESULTS_DIR", help="a directory written by run")
    parser.add_argument("run_id", metavar="RUN_ID", help="the run (see the runs table)")
    parser.add_argument("--seed", type=int, default=0, help="first episode's reset seed")
    parser.add_argument(
        "--teacher", action="store_true", help="play the teacher (planner) of a learner method"
    )
    parser.add_argument(
        "--stochastic", action="store_true", help="sample the policy's actions (not its mean)"
    )
    _add_import(parser)


def _import_tasks(imports: list[str]) -> None:
    """Import the user's task modules (paths relative to the current directory)."""
    from mbtrpo.sweep_file import SweepFileError, import_task_modules

    try:
        import_task_modules(imports, Path.cwd())
    except SweepFileError as error:
        _fail(str(error).replace("imports:", "--import:", 1))


def _printable(text: str) -> str:
    """``text`` with control characters escaped: a user's ``\r`` must not break the line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _fail(message: str) -> NoReturn:
    for line in message.split("\n"):  # a damaged store: one line per damaged file
        print(f"mbtrpo: error: {_printable(line)}", file=sys.stderr)
    raise SystemExit(EXIT_BAD_INPUT)


def _format_goals(goals: int, mean: float, std: float) -> str:
    if goals == 0:
        return "reached the goal 0 times"
    spread = "" if math.isnan(std) else f" ± {std:.1f}"
    return f"reached the goal {goals} times ({mean:.1f}{spread} steps)"


def _progress_total(config: ExperimentConfig) -> int:
    """Progress-bar steps: one per teacher epoch and one per learner evaluation."""
    method = config.method_record
    total = config.teacher.epochs if method.planner is not None else 0
    if method.learner:
        total += config.learner.max_evaluations()
    return total


def _run(args: argparse.Namespace) -> int:
    from mbtrpo.methods import device_of
    from mbtrpo.pipeline import run_experiment
    from mbtrpo.progress import Progress
    from mbtrpo.results import ResultsError, ResultStore
    from mbtrpo.store_check import verify_store

    _import_tasks(args.imports)
    if args.tensorboard:
        from mbtrpo.results import ResultsError, probe_writable
        from mbtrpo.tracking import check_available

        problem = check_available(["tensorboard"])
        if problem is not None:
            _fail(problem)
        try:
            probe_writable(Path(args.tensorboard), "--tensorboard")
        except ResultsError as error:
            _fail(str(error))
    overrides: dict[str, Any] = {}
    for key, value in (("task", args.task), ("method", args.method), ("seed", args.seed)):
        if value is not None:
            overrides[key] = value
    if args.epochs is not None:
        overrides["teacher.epochs"] = args.epochs
    if args.no_aggregation:
        overrides["teacher.aggregation"] = False
    try:
        file_values = read_config_file(args.config) if args.config else {}
        assignments = [parse_assignment(text) for text in args.assignments]
        config = build_config(file_values, overrides, assignments)
        device_of(config)  # a device this machine lacks is bad input, before any write
        store = ResultStore.open(args.out)
        verify_store(store.root)
    except (ConfigError, ResultsError) as error:
        _fail(str(error))
    for warning in config.warnings():
        print(f"warning: {warning}", file=sys.stderr)

    from tqdm import tqdm

    label = f"{config.method} on {config.task} (seed {config.seed})"
    # No bar for a run that is already finished: it would only flash before the summary line.
    finished = store.is_finished(config.task, config.method, config.run_id()) and not args.force
    if finished:
        from mbtrpo.pipeline import code_version

        run = store.read_run("runs", config.task, config.method, config.run_id()).iloc[0]
        if str(run["code_version"]) != code_version():
            print(
                f"note: run {config.run_id()} was made by code {run['code_version']}, this is "
                f"{code_version()}; --force runs it again",
                file=sys.stderr,
            )
    with tqdm(
        total=_progress_total(config),
        desc=label,
        unit="stage",
        disable=args.quiet or finished,
        leave=False,
    ) as bar:
        from mbtrpo.tasks import make_task

        task = make_task(config.task, config.task_options)

        def on_epoch(metrics: EpochMetrics) -> None:
            shown: dict[str, Any] = {"epoch": metrics.epoch, "reward": f"{metrics.reward:.0f}"}
            if task.goal is not None:  # only the metrics the task defines
                shown["goals"] = metrics.goals
            if task.collision is not None:
                shown["collisions"] = metrics.collisions
            bar.set_postfix(shown)
            bar.update()
            if board is not None:
                board.on_epoch(metrics)

        def on_evaluation(evaluation: Evaluation) -> None:
            bar.set_postfix(
                learner_samples=evaluation.learner_samples,
                eval_return=f"{evaluation.return_mean:.1f}",
            )
            bar.update()
            if board is not None:
                board.on_evaluation(evaluation)

        pretrain_epochs = config.dynamics.pretrain_epochs

        def on_pretrain_epoch(epoch: int, loss: float) -> None:
            bar.set_postfix(model_pretraining=f"{epoch}/{pretrain_epochs}", loss=f"{loss:.3f}")

        board = None
        tensorboard_dir = None
        if args.tensorboard and not finished:
            from mbtrpo.tracking import RunBoard

            run_name = f"{config.task}-{config.method}-seed{config.seed}-{config.run_id()}"
            board = RunBoard(Path(args.tensorboard), run_name)
            tensorboard_dir = str(board.directory)
        try:
            progress = Progress(on_epoch, on_evaluation, tensorboard_dir, on_pretrain_epoch)
            summary = run_experiment(config, store, progress, force=args.force)
        finally:
            if board is not None:
                board.close()

    if summary.status != "ok":
        print(f"{label}: failed: {summary.error}; recorded in {args.out}", file=sys.stderr)
        return EXIT_RUN_FAILED
    prefix = "already finished, nothing run: " if summary.skipped else ""
    parts = []
    if summary.planner_steps > 0:
        from mbtrpo.tasks import make_task

        task = make_task(config.task, config.task_options)
        teacher = []  # only the metrics the task defines (HalfCheetah has no goal, no collisions)
        if task.goal is not None:
            teacher.append(
                _format_goals(summary.goals, summary.steps_to_goal_mean, summary.steps_to_goal_std)
            )
        if task.collision is not None:
            teacher.append(f"{summary.collisions} collision steps")
        teacher.append(f"{summary.planner_steps} planner steps")
        if config.dynamics.planning_precision == "auto" and summary.planning_precision:
            teacher.append(f"planned in {summary.planning_precision} (auto)")
        parts.append("teacher " + ", ".join(teacher))
    if summary.eval_first is not None and summary.eval_last is not None:
        parts.append(
            f"learner eval return {summary.eval_first:.1f} -> {summary.eval_last:.1f} "
            f"after {summary.learner_samples} TRPO steps"
        )
    print(
        f"{prefix}{label}: {'; '.join(parts)}; {summary.real_samples} real samples, "
        f"{summary.wall_time_s:.0f} s; results in {args.out} (run {summary.run_id})"
    )
    return EXIT_OK


def _sweep(args: argparse.Namespace) -> int:
    from mbtrpo.sweep import SweepError, print_summary, run_sweep
    from mbtrpo.sweep_file import SweepFileError, load_sweep

    try:
        sweep = load_sweep(args.file)
        _warn_once(sweep.configs)
        out = args.out or f"results/{sweep.name}"
        if args.dry_run:
            return _dry_run(sweep, out, args.resume)
        outcome = run_sweep(
            sweep, out, args.address, args.resume, args.shared_storage, args.executor
        )
    except (SweepFileError, SweepError) as error:
        _fail(str(error))
    except KeyboardInterrupt:  # Ctrl-C: the runs under way wrote nothing, the finished are kept
        print(
            "mbtrpo: sweep interrupted; its finished runs are kept: run it again with --resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    from mbtrpo.results import ResultsError
    from mbtrpo.storage import is_uri

    try:  # the work is done: a summary that cannot be made is a line, never a traceback
        print_summary(out if is_uri(out) else str(Path(out).resolve()), outcome)
    except ResultsError as error:
        print(f"mbtrpo: no summary: {_printable(str(error))}", file=sys.stderr)
    unfinished = outcome.total - outcome.ok - outcome.failed
    if unfinished:  # e.g. a Ctrl-C on Ray: Tune stops its trials and returns as if done
        print(
            f"mbtrpo: {unfinished} of the sweep's {outcome.total} runs did not finish; "
            "run it again with --resume",
            file=sys.stderr,
        )
        return EXIT_RUN_FAILED
    return EXIT_OK if outcome.failed == 0 else EXIT_RUN_FAILED


def _warn_once(configs: list[ExperimentConfig]) -> None:
    """Each distinct configuration warning of a sweep's runs, once, with how many it concerns."""
    counts: dict[str, int] = {}
    for config in configs:
        for warning in config.warnings():
            counts[warning] = counts.get(warning, 0) + 1
    for warning, count in counts.items():
        print(f"warning: {count} of {len(configs)} runs: {warning}", file=sys.stderr)


def _dry_run(sweep: Any, out: str, resume: bool) -> int:
    """List what a sweep would run and estimate its CPU time; writes nothing, starts no Ray."""

    from mbtrpo.estimate import estimate_seconds, rates_from
    from mbtrpo.results import ResultsError, ResultStore
    from mbtrpo.store_check import verify_store
    from mbtrpo.tasks import make_task

    try:
        store = ResultStore.open(out)  # probes --out as the sweep would; writes nothing
        verify_store(store.root)
        runs = store.read("runs")
    except ResultsError as error:
        _fail(str(error))
    root = store.root
    status = dict(zip(runs["run_id"], runs["status"], strict=True))
    present = sum(config.run_id() in status for config in sweep.configs)
    pretrain = {task: make_task(task).pretrain_samples for task in {c.task for c in sweep.configs}}
    rates = rates_from(runs, pretrain)
    total, sources, rows = 0.0, set(), []
    for config in sweep.configs:
        done = status.get(config.run_id()) == "ok"
        seconds, used = (
            (0.0, []) if done else estimate_seconds(config, rates, pretrain[config.task])
        )
        total += seconds
        sources |= set(used)
        state = "finished" if done else f"to run, ~{seconds / 60:.1f} CPU-min"
        rows.append(
            f"  {config.task}/{config.method}/seed{config.seed} ({config.run_id()}): {state}"
        )
    print(f"sweep {sweep.name}: {len(sweep.configs)} runs; results in {root}")
    if present and not resume:
        print(f"note: {root} already holds {present} of them: the sweep needs --resume")
    print("\n".join(rows))
    for source in sorted(sources):
        print(f"  rate: {source}")
    from mbtrpo.sweep import usable_cpus

    cores = usable_cpus()
    slots = max(1, int(cores // sweep.cpus_per_trial))
    print(
        f"estimate: {total / 3600:.1f} CPU-hours, about {total / 3600 / slots:.1f} h here "
        f"({slots} trials at a time on {cores} cores); rough: see mbtrpo/estimate.py"
    )
    return EXIT_OK


def _tune(args: argparse.Namespace) -> int:
    from mbtrpo.sweep import SweepError
    from mbtrpo.sweep_file import SweepFileError
    from mbtrpo.tune_search import run_tune

    try:
        root = run_tune(args.file, args.out, args.address, args.resume, args.shared_storage)
    except (SweepFileError, SweepError) as error:
        _fail(str(error))
    best = root / "best_config.yaml"
    print(
        f"search finished: trials in {root / 'trials.parquet'}; "
        + (f"best configuration in {best}" if best.is_file() else "no trial finished")
    )
    return EXIT_OK


def _summary(args: argparse.Namespace) -> int:
    from mbtrpo.results import ResultsError, ResultStore
    from mbtrpo.store_check import verify_store
    from mbtrpo.summary import format_summary, summary_table

    try:
        store = ResultStore.open(args.results, create=False)
        verify_store(store.root)
        table = summary_table(store)
    except ResultsError as error:
        _fail(str(error))
    print(format_summary(table))
    return EXIT_OK


def _load_for_replay(args: argparse.Namespace) -> Any:
    from mbtrpo.artifacts import load_run
    from mbtrpo.results import ResultsError

    _import_tasks(args.imports)
    if args.seed < 0:
        _fail(f"--seed {args.seed}: must be >= 0")
    try:
        run = load_run(args.results, args.run_id)
    except (ResultsError, ConfigError) as error:
        _fail(str(error))
    if args.teacher and run.planner is None:
        _fail(f"run {args.run_id} ({run.config.method}) has no teacher")
    return run


def _evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    from mbtrpo.replay import evaluate_run

    if args.episodes <= 0 or args.episodes > 1000:
        _fail(f"--episodes {args.episodes}: must be in 1..1000")
    run = _load_for_replay(args)
    try:
        returns = evaluate_run(run, args.episodes, args.seed, args.teacher, args.stochastic)
    except ValueError as error:  # e.g. a teacher-only run whose model was not kept
        _fail(str(error))
    who = "teacher" if args.teacher or run.policy is None else "policy"
    mode = "stochastic" if args.stochastic else "deterministic"
    spread = f" ± {np.std(returns, ddof=1):.1f}" if len(returns) > 1 else ""
    print(
        f"run {args.run_id} ({run.config.method} on {run.config.task}, {who}, {mode}): "
        f"return {np.mean(returns):.1f}{spread} over {len(returns)} episodes"
    )
    return EXIT_OK


def _render(args: argparse.Namespace) -> int:
    from mbtrpo.replay import render_run
    from mbtrpo.results import ResultsError, probe_writable

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".png"):
        _fail(f"--out {out}: write a .gif (the episode) or a .png (its last frame)")
    if out.is_dir():
        _fail(f"--out {out}: is a directory")
    try:
        probe_writable(out.parent, "--out")  # before the episode, not after it
    except ResultsError as error:
        _fail(str(error))
    run = _load_for_replay(args)
    try:
        frames = render_run(run, out, args.seed, args.teacher, args.stochastic)
    except (ValueError, OSError) as error:
        _fail(str(error))
    print(f"{out}: one episode of run {args.run_id}, {frames} frames")
    return EXIT_OK


def _check(args: argparse.Namespace) -> int:
    from mbtrpo.results import ResultsError, ResultStore
    from mbtrpo.store_check import check_store, quarantine

    try:
        store = ResultStore.open(args.results, create=False)
    except ResultsError as error:
        _fail(str(error))
    problems = check_store(store.root)
    for problem in problems:
        kind = "damaged" if problem.damage else "leftover"
        print(f"{kind}: {problem.line()}")
    if not problems:
        print(f"{store.root}: sound")
        return EXIT_OK
    if not args.repair:
        damaged = sum(p.damage for p in problems)
        print(
            f"{damaged} damaged, {len(problems) - damaged} leftover; "
            f"`mbtrpo check {args.results} --repair` moves them aside"
        )
        return EXIT_RUN_FAILED if damaged else EXIT_OK
    moved = quarantine(store.root, problems)
    for source, destination in moved:
        print(f"moved {source} -> {destination}")
    left = [p for p in check_store(store.root) if p.damage]
    if left:
        print(f"still damaged after repair: {len(left)} files", file=sys.stderr)
        return EXIT_RUN_FAILED
    print(f"{store.root}: sound; {len(moved)} files moved aside, none deleted")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mbtrpo`` console script; returns the exit code."""
    args = _parser().parse_args(argv)
    if args.command == "run":
        return _run(args)
    if args.command == "sweep":
        return _sweep(args)
    if args.command == "summary":
        return _summary(args)
    if args.command == "check":
        return _check(args)
    if args.command == "evaluate":
        return _evaluate(args)
    if args.command == "render":
        return _render(args)
    if args.command == "tune":
        return _tune(args)
    if args.command == "report":
        from mbtrpo.report import run as run_report

        return run_report(args)
    raise AssertionError(f"unhandled command {args.command}")


if __name__ == "__main__":
    sys.exit(main())
