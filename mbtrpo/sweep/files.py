"""Sweep files: YAML grids of experiments (task × method × seed × overrides), validated.

A sweep file looks like::

    name: fig8                      # also the default experiment name of its runs
    description: Pothole learners, 10 seeds
    imports: []                     # modules or .py files that register extra tasks
    base:                           # configuration values for every run (nested or dotted)
      teacher: {epochs: 30}
    grids:
      - tasks: [pothole]
        methods: [trpo, mbmf, mbtrpo]
        seeds: [0, 1, 2]
        set: {learner.timesteps: 100000}   # dotted overrides for this grid only
    include: [other.yaml]           # more sweep files (paths relative to this one)
    cpus_per_trial: 1
    gpus_per_trial: 0               # e.g. 0.25: four trials share a GPU (with device auto/cuda)
    max_failures: 2                 # retries of a trial whose worker dies
    tracking: [mlflow]              # live tracking: tensorboard, mlflow, wandb (Tune's callbacks)

The grids set each run's task, method and seed, and ``experiment`` (else ``name``) its
experiment: those four are refused in ``base`` and in a grid's ``set``. A file included many
times is read once.

Every problem — a missing or unreadable file, bad YAML, an unknown key, a bad value, a config
value that the experiment configuration rejects — raises :class:`SweepFileError` with a one-line
message naming the file and the place.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import sys
from pathlib import Path
from typing import Any, TypeVar

from pydantic import Field, ValidationError, model_validator

from mbtrpo.config.building import build_from_base
from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.method_table import MethodName, method_named
from mbtrpo.config.reads import given_keys, unread_warning
from mbtrpo.config.sections import ConfigError
from mbtrpo.config.strict_yaml import (
    Float,
    InputError,
    Int,
    StrictModel,
    describe,
    read_yaml_mapping,
)
from mbtrpo.errors import error_line, fail, long_name, printable
from mbtrpo.sweep.tracking import Tracker, check_available


class SweepFileError(InputError):
    """A sweep or tune file that cannot be used; the message is one line and names the place."""


RUN_IDENTITY = {"experiment": "name", "task": "tasks", "method": "methods", "seed": "seeds"}
"""What a sweep file sets for each run itself (by its ``experiment`` or ``name`` and its grids'
lists), so never in ``base`` or a grid's ``set``: there it overrode the grid's lists without a
word (nine runs became one) or was dropped."""


class Grid(StrictModel):
    """One block of the grid: every combination of its tasks, methods and seeds."""

    tasks: list[str] = Field(min_length=1)
    methods: list[MethodName] = Field(min_length=1)
    seeds: list[Int] = Field(min_length=1)
    set: dict[str, Any] = Field(default_factory=dict)
    """Dotted configuration overrides applied to this grid's runs."""


RESOURCE_STEP = 0.0001
"""The smallest resource amount Ray represents (its fractional precision)."""

SAFE_NAME = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
"""What a sweep or search name may be: it names directories (``results/<name>``, Tune's)."""


class TrialsSpec(StrictModel):
    """What sweep files and tune files share: a name, task imports, trial sizes, tracking."""

    name: str = Field(pattern=SAFE_NAME)
    description: str = ""
    imports: list[str] = Field(default_factory=list)
    base: dict[str, Any] = Field(default_factory=dict)
    # Float, not float: `cpus_per_trial: true` must not pass as 1 CPU.
    cpus_per_trial: Float = Field(1.0, gt=0)
    gpus_per_trial: Float = Field(0.0, ge=0)
    """GPUs (or fractions) Ray gives each trial; a trial with none sees no GPU."""
    tracking: list[Tracker] = Field(default_factory=list)
    """Live tracking through Ray Tune's callbacks: ``tensorboard``, ``mlflow``, ``wandb``."""
    mlflow_tracking_uri: str | None = None
    """MLflow's tracking URI; default ``MLFLOW_TRACKING_URI``, else a file store in OUT/mlruns."""

    @model_validator(mode="after")
    def _base_sets_no_run_identity(self) -> TrialsSpec:
        for key in self.base:
            if key in RUN_IDENTITY:
                raise ValueError(f"base.{key}: the file sets it for each run, not its base")
        return self

    @model_validator(mode="after")
    def _ray_can_hold_the_resources(self) -> TrialsSpec:
        # Ray counts resources in steps of 0.0001 and gives whole GPUs above one; a request it
        # cannot represent would otherwise reach it (or, locally, start a worker per run).
        if self.cpus_per_trial < RESOURCE_STEP:
            raise ValueError(f"cpus_per_trial {self.cpus_per_trial:g}: below Ray's 0.0001")
        gpus = self.gpus_per_trial
        if 0 < gpus < RESOURCE_STEP or (gpus > 1 and not gpus.is_integer()):
            raise ValueError(
                f"gpus_per_trial {gpus:g}: a fraction of one GPU (at least 0.0001) or whole GPUs"
            )
        return self


class SweepSpec(TrialsSpec):
    """The contents of one sweep file (before includes are resolved)."""

    experiment: str | None = None
    """Experiment name of the runs; defaults to ``name``."""
    include: list[str] = Field(default_factory=list)
    grids: list[Grid] = Field(default_factory=list)
    max_failures: Int = Field(2, ge=0, le=100)


SpecT = TypeVar("SpecT", bound=TrialsSpec)


def read_spec(path: Path, what: str, model: type[SpecT]) -> SpecT:
    """A sweep or tune file (``what``) read, validated by ``model`` and its trackers checked to be
    installed; every problem is a :class:`SweepFileError` of one line naming the file."""
    values = read_spec_file(path, what)
    try:
        spec = model.model_validate(values)
    except ValidationError as error:
        raise SweepFileError(f"{what} {printable(str(path))}: {describe(error)}") from None
    unavailable = check_available(list(spec.tracking))
    if unavailable is not None:
        raise SweepFileError(f"{what} {printable(str(path))}: {unavailable}")
    return spec


def read_spec_file(path: Path, what: str) -> dict[str, Any]:
    """A sweep or tune file's top-level mapping; empty files are refused."""
    values = read_yaml_mapping(path, what, SweepFileError)
    if not values:
        raise SweepFileError(f"{what} {printable(str(path))}: empty")
    return values


def import_task_modules(imports: list[str], relative_to: Path) -> None:
    """Import modules (``package.module``) or files (``path/to/file.py``) that register tasks.

    Any failure of a user's module is bad input, one line: an exception, and also a
    ``SystemExit`` (a module that calls ``sys.exit()`` must not end the command with its own
    code, nor after work). A ``KeyboardInterrupt`` is the user's Ctrl-C and goes through.
    """
    for entry in imports:
        shown = printable(entry)
        if entry.endswith(".py"):
            too_long = long_name(relative_to / entry)
            if too_long is not None:
                raise SweepFileError(f"imports: cannot load {shown} ({too_long})")
            path = (relative_to / entry).resolve()
            name = f"mbtrpo_user_{path.stem}"
            if name in sys.modules:
                continue
            spec = importlib.util.spec_from_file_location(name, path)
            if spec is None or spec.loader is None or not path.exists():
                raise SweepFileError(f"imports: cannot load {shown} ({printable(str(path))})")
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except (Exception, SystemExit) as error:
                del sys.modules[name]
                raise SweepFileError(
                    f"imports: {shown} failed: {error_line(error, joined=True, typed=True)}"
                ) from None
        else:
            try:
                importlib.import_module(entry)
            except (Exception, SystemExit) as error:
                raise SweepFileError(
                    f"imports: cannot import {shown} ({error_line(error, joined=True, typed=True)})"
                ) from None


def resolve_imports(imports: list[str], relative_to: Path) -> list[str]:
    """``imports`` with ``.py`` paths made absolute (workers import from ``/``)."""
    return [
        str((relative_to / entry).resolve()) if entry.endswith(".py") else entry
        for entry in imports
    ]


class Sweep:
    """A resolved sweep: the experiment configurations to run, in order, without duplicates."""

    def __init__(
        self,
        name: str,
        configs: list[ExperimentConfig],
        imports: list[str],
        cpus_per_trial: float,
        max_failures: int,
        gpus_per_trial: float = 0.0,
        tracking: list[str] | None = None,
        mlflow_tracking_uri: str | None = None,
    ) -> None:
        self.name = name
        self.configs = configs
        self.imports = imports
        """Absolute paths or module names to import in every worker."""
        self.cpus_per_trial = cpus_per_trial
        self.gpus_per_trial = gpus_per_trial
        self.max_failures = max_failures
        self.tracking = tracking or []
        self.mlflow_tracking_uri = mlflow_tracking_uri
        self.unread: list[str] = []
        """One line per place of the file that gives settings none of its methods read
        (:func:`mbtrpo.config.reads.unread_warning`), printed as warnings."""
        self.selection = ""
        """How ``--only`` narrowed the file (``"6 in the file, --only method=mbtrpo"``), or
        empty for the whole file (:func:`mbtrpo.sweep.selection.select_runs`)."""

    def runs_text(self) -> str:
        """``"2 runs"``, or ``"2 runs (6 in the file, --only method=mbtrpo)"`` for a part."""
        count = f"{len(self.configs)} run{'' if len(self.configs) == 1 else 's'}"
        return f"{count} ({self.selection})" if self.selection else count


def _unread(spec: SweepSpec, path: Path) -> list[str]:
    """Warnings for the settings of ``spec`` that no method they apply to reads: ``base`` is
    every grid's, a grid's ``set`` its own methods'."""
    where = f"sweep file {printable(str(path))}"
    methods = [method_named(name) for grid in spec.grids for name in grid.methods]
    found = [unread_warning(methods, given_keys(spec.base), f"{where}: base")]
    for index, grid in enumerate(spec.grids):
        grid_methods = [method_named(name) for name in grid.methods]
        found.append(unread_warning(grid_methods, grid.set, f"{where}: grids[{index}].set"))
    return [line for line in found if line is not None]


def _expand(spec: SweepSpec, path: Path) -> list[ExperimentConfig]:
    configs = []
    for index, grid in enumerate(spec.grids):
        for key in grid.set:
            if key in RUN_IDENTITY:
                setter = (
                    "the file's experiment (or name)"
                    if key == "experiment"
                    else (f"the grid's {RUN_IDENTITY[key]}")
                )
                raise SweepFileError(
                    f"sweep file {printable(str(path))}: grids[{index}].set.{key}: {setter} "
                    + ("sets it" if key == "experiment" else "set it")
                )
        for task in grid.tasks:
            for method in grid.methods:
                for seed in grid.seeds:
                    overrides = {
                        "experiment": spec.experiment or spec.name,
                        "task": task,
                        "method": method,
                        "seed": seed,
                    }
                    try:
                        config = build_from_base(spec.base, overrides, list(grid.set.items()))
                    except ConfigError as error:
                        raise SweepFileError(
                            f"sweep file {printable(str(path))}: grids[{index}]: {error}"
                        ) from None
                    configs.append(config)
    return configs


MAX_RUNS = 100_000
"""The most runs one sweep file (with its includes) may make: its grids' products are counted
before any run is built (building 10**9 of them took minutes and gigabytes before it failed)."""


def counted_runs(path: Path, seen: set[Path] | None = None) -> int:
    """The runs ``path``'s grids and includes make before duplicates are dropped: the sum of
    each grid's ``len(tasks) × len(methods) × len(seeds)``, each file counted once (as
    :func:`load_sweep` reads it once). Only the files are read, no run is built; a file that
    cannot be read or validated counts nothing here (:func:`load_sweep` names its problem)."""
    seen = set() if seen is None else seen
    if path.resolve() in seen:
        return 0  # read already, or an include loop (refused by load_sweep)
    seen.add(path.resolve())
    try:
        spec = SweepSpec.model_validate(read_spec_file(path, "sweep file"))
    except (SweepFileError, ValidationError):
        return 0
    total = sum(len(g.tasks) * len(g.methods) * len(g.seeds) for g in spec.grids)
    return total + sum(counted_runs(path.parent / child, seen) for child in spec.include)


def load_sweep(
    path: str | Path,
    _chain: tuple[Path, ...] = (),
    _loaded: dict[Path, Sweep] | None = None,
) -> Sweep:
    """Read, validate and expand a sweep file and the files it includes.

    ``_chain``: the files whose includes led here, outermost first; a file already in it is
    an include loop, refused with the whole chain named (``a.yaml -> b.yaml -> a.yaml``).
    ``_loaded``: the files already read in this load, by resolved path: a file included many
    times (a diamond, allowed) is read once, where re-reading it made the time exponential
    in the depth of the includes. A sweep of more than :data:`MAX_RUNS` runs is refused before
    any is built (:func:`counted_runs`).
    """
    path = Path(path)
    loaded: dict[Path, Sweep] = {} if _loaded is None else _loaded
    resolved = [link.resolve() for link in _chain]
    if path.resolve() in resolved:
        loop = (*_chain[resolved.index(path.resolve()) :], path)
        names = " -> ".join(printable(str(link)) for link in loop)
        raise SweepFileError(f"sweep file {printable(str(_chain[-1]))}: include loop {names}")
    if path.resolve() in loaded:
        return loaded[path.resolve()]
    if not _chain:  # counted before any run is built: one line, whatever the grids' size
        runs = counted_runs(path)
        if runs > MAX_RUNS:
            raise SweepFileError(
                f"sweep file {printable(str(path))}: its grids make {runs:,} runs, at most "
                f"{MAX_RUNS:,} in one sweep (split it into several files)"
            )
    spec = read_spec(path, "sweep file", SweepSpec)
    imports = resolve_imports(spec.imports, path.parent)
    import_task_modules(imports, path.parent)
    configs = _expand(spec, path)
    unread = _unread(spec, path)
    for included in spec.include:
        child = load_sweep(path.parent / included, (*_chain, path), loaded)
        configs += child.configs
        unread += [line for line in child.unread if line not in unread]
        imports += [entry for entry in child.imports if entry not in imports]
    if not configs:
        raise SweepFileError(
            f"sweep file {printable(str(path))}: no experiments (add grids or include)"
        )
    unique: dict[str, ExperimentConfig] = {}
    for config in configs:
        unique.setdefault(config.run_id(), config)
    if not _chain:  # the whole sweep is known: a user's task must build (once per options)
        refuse_unbuildable_tasks(list(unique.values()), f"sweep file {printable(str(path))}")
    loaded[path.resolve()] = sweep = Sweep(
        spec.name,
        list(unique.values()),
        imports,
        spec.cpus_per_trial,
        spec.max_failures,
        spec.gpus_per_trial,
        list(spec.tracking),
        spec.mlflow_tracking_uri,
    )
    sweep.unread = unread
    return sweep


def refuse_unbuildable_tasks(configs: list[ExperimentConfig], where: str) -> None:
    """Raise :class:`SweepFileError` for the first task of ``configs`` registered by a user's
    module that cannot be built here (:func:`mbtrpo.tasks.task_problem`); the built-in tasks
    are left alone (building Pothole imports torch, which a sweep's driver does not need),
    but for a run with a ``transfer.behaviour_filter``, whose keys must be measures of its
    task (:func:`mbtrpo.tasks.behaviour_filter_problem`)."""
    from mbtrpo.tasks import BUILT_IN_TASKS, behaviour_filter_problem, task_problem

    asked: set[tuple[str, str]] = set()
    filters: set[tuple[str, str, str]] = set()
    for config in configs:
        key = (config.task, json.dumps(config.task_options, sort_keys=True))
        wanted = config.transfer.behaviour_filter
        if wanted and config.method_record.transfers:  # a misspelt key: refused before the teacher
            asked_filter = (*key, json.dumps(wanted, sort_keys=True))
            if asked_filter not in filters:
                filters.add(asked_filter)
                problem = behaviour_filter_problem(config.task, config.task_options, wanted)
                if problem is not None:
                    raise SweepFileError(f"{where}: {problem}")
        if config.task in BUILT_IN_TASKS or key in asked:
            continue
        asked.add(key)
        problem = task_problem(config.task, config.task_options, make_env=False)
        if problem is not None:
            raise SweepFileError(f"{where}: {problem}")


def import_tasks_or_fail(imports: list[str]) -> None:
    """The command line's ``--import``: the user's task modules (paths relative to the current
    directory); a problem ends the command with one line and exit code 2."""
    try:
        import_task_modules(imports, Path.cwd())
    except SweepFileError as error:
        fail(str(error).replace("imports:", "--import:", 1))
