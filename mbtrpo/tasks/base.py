"""What a task is: a gymnasium environment plus the reward the planners evaluate on predictions.

The planners never call the real environment's reward: they roll action sequences through the
learned dynamics model and score the *predicted* states with :attr:`Task.reward`, batched over the
whole population. Adding a task for any gymnasium environment with a ``Box`` action space is
therefore a matter of writing that reward (and, optionally, the collision and goal predicates
that the safety and effectiveness metrics count) and calling :func:`register_task`. Nothing in the
planners or the teacher changes.
"""

from __future__ import annotations

import numbers
import re
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
from pydantic import BaseModel, ValidationError

from mbtrpo.config.strict_yaml import describe
from mbtrpo.errors import error_line
from mbtrpo.types import BatchedPredicate, BatchedReward, EpisodeBehaviour, EpisodeGait

if TYPE_CHECKING:  # torch only where a task is built: validating a config needs none of it
    from torch import Tensor


@dataclass(frozen=True)
class Task:
    """A gymnasium environment id coupled with its batched reward and metric predicates."""

    name: str
    """Short name used in configs, the CLI and the result store (e.g. ``"pothole"``)."""
    env_id: str
    """Gymnasium id passed to ``gymnasium.make``; its action space must be a ``Box``."""
    reward: BatchedReward
    """Reward of transitions, batched; must agree with the environment's own reward."""
    collision: BatchedPredicate | None = None
    """Which transitions are collisions (safety metric); None if the task has no such notion."""
    goal: BatchedPredicate | None = None
    """Which transitions reach the goal (effectiveness metric); None if the task has no goal."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for ``gymnasium.make``."""
    pretrain_samples: int = 3000
    """Default size of the random data set D_rand that pretrains the dynamics model."""
    transfer_samples: int = 10_000
    """Default number of planner transitions cloned into the learner's initial policy."""
    behaviour: EpisodeBehaviour | None = None
    """How a policy behaved in one real episode, as named numbers (see
    :data:`~mbtrpo.types.EpisodeBehaviour`; called through :func:`episode_behaviour`); None if
    the task describes none."""
    episode_steps: int | None = None
    """The episode limit (steps) where the environment's registration does not say it (a
    wrapper registered around another id); only the dry run's estimate reads it."""
    behaviour_names: tuple[str, ...] = ()
    """The measure names :attr:`behaviour` returns; empty: not declared (a
    ``transfer.behaviour_filter`` key is then checked only against the measured episodes)."""
    gait: EpisodeGait | None = None
    """Which gait one episode shows, from its :attr:`behaviour` measures (see
    :data:`~mbtrpo.types.EpisodeGait`); the report counts how many learners end in each. None
    if the task names no gaits."""
    gaits: tuple[str, ...] = ()
    """The names :attr:`gait` returns, in the order the report shows them."""

    def make_env(self, **overrides: Any) -> gym.Env[Any, Any]:
        """Create the environment, checking that its action space is a ``Box``."""
        env = gym.make(self.env_id, **{**self.env_kwargs, **overrides})
        if not isinstance(env.action_space, gym.spaces.Box):
            env.close()
            raise TypeError(
                f"task {self.name!r}: planners need a Box action space, "
                f"{self.env_id} has {type(env.action_space).__name__}"
            )
        return env


def episode_behaviour(
    task: Task, states: Tensor, actions: Tensor, next_states: Tensor
) -> dict[str, float] | None:
    """The task's behaviour measures of one episode: ``{measure: float}``, or None when the task
    has no :attr:`Task.behaviour` hook or the episode has no transition.

    ``states[T, S]``, ``actions[T, A]``, ``next_states[T, S]``: the episode's T real transitions
    in order. Every value is converted to a Python float (a hook may return ints, numpy or 0-d
    tensor numbers). Raises :class:`ValueError`, in one line naming the task, when the three
    lengths differ or the hook returns anything but a mapping of ``str`` to numbers.
    """
    if task.behaviour is None:
        return None
    lengths = {len(states), len(actions), len(next_states)}
    if len(lengths) != 1:
        raise ValueError(
            f"task {task.name!r}: an episode's states, actions and next_states differ in length "
            f"({len(states)}, {len(actions)}, {len(next_states)})"
        )
    if len(states) == 0:
        return None
    measures = task.behaviour(states, actions, next_states)
    if not isinstance(measures, Mapping):
        raise ValueError(
            f"task {task.name!r}: its behaviour hook returned a {type(measures).__name__}, "
            "not a mapping of measure names to numbers"
        )
    converted: dict[str, float] = {}
    for key, value in measures.items():
        converted[_measure_name(task, key)] = _measure_value(task, key, value)
    return converted


def _measure_name(task: Task, key: object) -> str:
    if not isinstance(key, str):
        raise ValueError(
            f"task {task.name!r}: its behaviour hook returned the measure name {key!r:.40} of "
            f"type {type(key).__name__}, not a str"
        )
    return key


def _measure_value(task: Task, key: str, value: object) -> float:
    # numbers.Real takes Python and numpy numbers; a one-element tensor or array converts
    # through float() too. A str is refused although float("1.5") would take it: a hook that
    # returns text has a bug, not a measurement.
    if isinstance(value, numbers.Real):
        return float(value)
    if not isinstance(value, (str, bytes)) and hasattr(value, "__float__"):
        try:
            return float(value)
        except (TypeError, ValueError, RuntimeError):  # torch says RuntimeError for [n > 1]
            pass
    raise ValueError(
        f"task {task.name!r}: its behaviour hook's measure {key!r} is a "
        f"{type(value).__name__} ({value!r:.40}), not a number"
    )


TaskFactory = Callable[..., Task]
"""``factory() -> Task``, or ``factory(options) -> Task`` for a task registered with options."""


@dataclass(frozen=True)
class _Registered:
    factory: TaskFactory
    options: type[BaseModel] | None


_REGISTRY: dict[str, _Registered] = {}


TASK_NAME = re.compile(r"[a-z0-9][a-z0-9_.-]{0,63}")
"""What a task name may be (it names a directory of the result store)."""


def register_task(name: str, factory: TaskFactory, options: type[BaseModel] | None = None) -> None:
    """Make a task available by name to configs and ``mbtrpo run --task NAME``.

    ``factory`` is called each time the task is needed (it may build tensors or layouts). With
    ``options`` (a pydantic model, e.g. a :class:`~mbtrpo.config.strict_yaml.StrictModel`), a
    config's ``task_options:`` mapping is validated by that model and
    ``factory(validated_options)`` is called; without, the task takes no options and
    ``factory()`` is called.

    Registering a name twice replaces the earlier factory. A name is 1–64 lower-case letters,
    digits, ``-``, ``_`` or ``.``, starting with a letter or digit: it becomes a directory name
    of the result store (``task=NAME``). Raises :class:`ValueError` for another name.
    """
    if not TASK_NAME.fullmatch(name):
        raise ValueError(
            f"task name {name!r}: use 1-64 lower-case letters, digits, '-', '_' or '.', "
            "starting with a letter or digit"
        )
    _REGISTRY[name] = _Registered(factory, options)


def task_names() -> list[str]:
    """Names of all registered tasks, sorted."""
    return sorted(_REGISTRY)


def _registered(name: str) -> _Registered:
    if name not in _REGISTRY:
        raise KeyError(f"unknown task {name!r}; known tasks: {', '.join(task_names())}")
    return _REGISTRY[name]


def task_source_file(name: str) -> Path | None:
    """The file of the module that defines the registered task ``name``'s factory (None where
    it has none)."""
    module = sys.modules.get(getattr(_registered(name).factory, "__module__", ""))
    file = getattr(module, "__file__", None)
    return Path(file).resolve() if isinstance(file, str) else None


def task_source_files(name: str) -> tuple[Path, ...]:
    """The files of the code that defines the registered task ``name``: what a checkpoint's
    source fingerprint adds for a task of a user's module, sorted.

    The factory's module file, and where that module was imported by name from a package
    (``mytasks.cheetah``), every ``.py`` file of its outermost regular package (``mytasks/``;
    below a namespace package such as ``google.``, the first regular one): the factory usually
    builds its environment from the package's other modules, whose code a run computes with
    too. A module loaded from a path (``imports: [tasks/cheetah.py]``) or run as ``__main__``
    is its file alone."""
    from mbtrpo.provenance import python_files

    own = task_source_file(name)
    if own is None:
        return ()
    parts = str(getattr(_registered(name).factory, "__module__", "")).split(".")
    found = {own}
    for depth in range(1, len(parts)):
        package = sys.modules.get(".".join(parts[:depth]))
        file = getattr(package, "__file__", None)
        if isinstance(file, str):  # a regular package: its folder holds the rest of the code
            found.update(path.resolve() for _, path in python_files(Path(file).parent))
            break
    return tuple(sorted(found))


def task_options_model(name: str) -> type[BaseModel] | None:
    """The options model of the registered task ``name`` (None: it takes no options)."""
    return _registered(name).options


def _validated(name: str, options: Mapping[str, Any] | None) -> BaseModel | None:
    """``options`` validated by the options model of task ``name``; None for a task without."""
    model = _registered(name).options
    if model is None:
        if options:
            raise ValueError(f"task {name!r} takes no task_options (got {sorted(options)})")
        return None
    try:
        return model.model_validate(dict(options or {}))
    except ValidationError as error:
        raise ValueError(f"task_options: {describe(error)}") from None


def normalise_task_options(name: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` validated by the task's options model, as JSON values, keeping only those
    set away from their defaults (so that an option at its default leaves the run id alone).

    Raises :class:`ValueError` with a one-line message when the task takes no options or an
    option is invalid, :class:`KeyError` for an unknown task.
    """
    validated = _validated(name, options)
    return {} if validated is None else validated.model_dump(mode="json", exclude_defaults=True)


def make_task(name: str, options: Mapping[str, Any] | None = None) -> Task:
    """Build the registered task called ``name`` with its ``options`` (a ``task_options``
    mapping, validated by the task's options model). A KeyError names the known tasks; a
    ValueError names a bad option."""
    validated = _validated(name, options)
    factory = _registered(name).factory
    return factory() if validated is None else factory(validated)


def task_problem(
    name: str, options: Mapping[str, Any] | None = None, make_env: bool = True
) -> str | None:
    """Why the registered task ``name`` cannot be run here, in one line, or None: its factory
    fails or returns no :class:`Task`, its environment id is one gymnasium does not know, or
    (``make_env``) its environment cannot be made or has no ``Box`` action space. Asked before
    any work, so that a plugin's mistake is not found inside a run that has already made a
    store and recorded a failure. A sweep's driver asks without ``make_env``: an environment
    may be costly to make, or makeable only where trials run."""
    try:
        task = make_task(name, options)
    except Exception as error:  # a plugin's factory fails in its own way
        return f"task {name}: its factory failed ({error_line(error, typed=True)})"
    if not isinstance(task, Task):
        return f"task {name}: its factory returned a {type(task).__name__}, not a Task"
    try:
        if make_env:
            task.make_env().close()
        else:
            gym.spec(task.env_id)
    except Exception as error:  # gymnasium's NameNotFound, our TypeError for a Discrete space
        return f"task {name}: its environment {task.env_id}: {error_line(error, typed=True)}"
    return None


def task_measures(name: str, options: Mapping[str, Any] | None = None) -> tuple[bool, bool]:
    """``(counts goals, counts collisions)``: whether the task has those predicates
    (HalfCheetah has neither, so its teacher's zeros are not measurements).

    A task this process cannot build (a plugin not imported, a factory that fails here) is
    taken to count both, so that its numbers are shown rather than hidden."""
    try:
        task = make_task(name, options)
    except Exception:  # a display choice must never end the caller
        return True, True
    return task.goal is not None, task.collision is not None


def task_gaits(name: str, options: Mapping[str, Any] | None = None) -> Task | None:
    """The task ``name`` (with ``options``) where it names gaits (:attr:`Task.gait`), else
    None; None too for a task this process cannot build (a plugin not imported): the report
    then counts no gaits rather than failing."""
    try:
        task = make_task(name, options)
    except Exception:  # a display choice must never end the caller
        return None
    return task if task.gait is not None else None


def behaviour_filter_problem(
    name: str, options: Mapping[str, Any] | None, wanted: Mapping[str, float]
) -> str | None:
    """Why ``transfer.behaviour_filter`` ``wanted`` can match no episode of the task ``name``,
    in one line, or None: the task measures no behaviour, or a filter key is none of its
    declared measures (:attr:`Task.behaviour_names`). Asked before any work, so that a
    misspelt key is not found after an hour of teacher. A task that cannot be built here is
    left to :func:`task_problem`."""
    try:
        task = make_task(name, options)
    except Exception:
        return None
    if task.behaviour is None:
        return f"transfer.behaviour_filter: task {name!r} measures no behaviour (no behaviour hook)"
    unknown = sorted(set(wanted) - set(task.behaviour_names)) if task.behaviour_names else []
    if unknown:
        known = ", ".join(task.behaviour_names)
        return (
            f"transfer.behaviour_filter: task {name!r} measures no {', '.join(map(repr, unknown))} "
            f"(its measures: {known})"
        )
    return None
