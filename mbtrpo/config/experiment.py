"""One experiment's configuration, :class:`ExperimentConfig`, its run id and stored configs.

A configuration is built from defaults, then a YAML file (``--config``), then CLI flags, then
``--set section.key=value`` overrides (:mod:`mbtrpo.config.building`). Every field is checked
(unknown keys are errors), and any problem surfaces as a :class:`ConfigError` whose message names
the field in one line. What each method reads is :mod:`mbtrpo.config.method_table`'s; the
sections are :mod:`mbtrpo.config.sections`'.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Literal, TypeVar, cast

from pydantic import (
    Field,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from mbtrpo.config.method_table import (
    CONFIG_SECTIONS,
    EFF_PLANNER,
    Method,
    MethodName,
    PlannerKind,
    method_named,
)
from mbtrpo.config.sections import (
    MAX_EVALUATIONS,
    MAX_PLAN_SIZE,
    MAX_THREADS,
    SEED_LIMIT,
    STORED,
    CheckpointConfig,
    ConfigError,
    DynamicsConfig,
    EffectiveActionConfig,
    LearnerConfig,
    RandomShootingConfig,
    TeacherConfig,
    TransferConfig,
)
from mbtrpo.config.strict_yaml import Bool, Int, StrictModel, describe

StrictModelT = TypeVar("StrictModelT", bound=StrictModel)


class ExperimentConfig(StrictModel):
    """One experiment: a task, a method and a seed, with every stage's settings."""

    experiment: str = Field("default", min_length=1)
    """Free-form name grouping runs in the result store."""
    task: str = "pothole"
    """Registered task name (see ``mbtrpo.tasks.task_names()``)."""
    task_options: dict[str, Any] = Field(default_factory=dict)
    """Options handed to the task's factory, validated by the task's options model (Pothole:
    ``layout``, ``pothole_ends_episode``, ``reward``; :mod:`mbtrpo.tasks.pothole_options`).
    Stored with only the options set away from their defaults, so that an option at its
    default leaves the run id alone."""
    method: MethodName = EFF_PLANNER.name
    """A teacher alone (``rs-planner``, ``eff-planner``) or a learner (``trpo`` from scratch,
    ``mbmf``: random-shooting teacher -> BC -> TRPO, ``mbtrpo``: effective-action teacher ->
    BC -> TRPO)."""
    seed: Int = Field(0, ge=0, lt=SEED_LIMIT)
    """Seeds the environment, the random data, the model initialisation and the planner."""
    threads: Int = Field(1, gt=0, le=MAX_THREADS)
    """torch CPU threads of this run (1 suits one-CPU sweep trials)."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """Where the dynamics model trains and the planners run: ``auto`` takes CUDA when torch sees
    a GPU (and the CPU for int8 planning). The TRPO learner always runs on the CPU, which suits
    its small MLPs. Not part of the run id: it changes float rounding, not the experiment."""
    artifacts: Bool = True
    """Keep what the run trained (model, cloned policy, TRPO policy) beside its rows
    (:mod:`mbtrpo.run.artifacts`). Not part of the run id: it changes what is kept, not the run."""
    checkpoints: CheckpointConfig = CheckpointConfig()
    """When the run saves the state an interrupted run continues from. Not part of the run id."""
    dynamics: DynamicsConfig = DynamicsConfig()
    random_shooting: RandomShootingConfig = RandomShootingConfig()
    effective_action: EffectiveActionConfig = EffectiveActionConfig()
    teacher: TeacherConfig = TeacherConfig()
    transfer: TransferConfig = TransferConfig()
    learner: LearnerConfig = LearnerConfig()

    @model_validator(mode="before")
    @classmethod
    def _options_of_the_task(cls, values: Any, info: ValidationInfo) -> Any:
        if isinstance(info.context, dict) and info.context.get(STORED, False):
            return values
        if not isinstance(values, dict) or not isinstance(values.get("task_options", {}), dict):
            return values  # the field's own validation names the problem
        from mbtrpo.tasks import normalise_task_options, task_names

        task = values.get("task", cls.model_fields["task"].default)
        if not isinstance(task, str) or task not in task_names():
            return values  # the task's validator names the problem
        options = normalise_task_options(task, values.get("task_options", {}))
        return {**values, "task_options": options}

    @model_validator(mode="after")
    def _runnable(self, info: ValidationInfo) -> ExperimentConfig:
        if isinstance(info.context, dict) and info.context.get(STORED, False):
            return self  # a finished run is judged by the rules it ran under
        method = self.method_record
        if method.transfers and self.teacher.epochs == 0:
            raise ValueError(
                f"method {self.method} clones the planner's transitions: teacher.epochs must "
                "be at least 1"
            )
        rs, eff = self.random_shooting, self.effective_action
        plan_size = {
            PlannerKind.RANDOM_SHOOTING: rs.num_sequences * rs.horizon,
            PlannerKind.EFFECTIVE_ACTION: eff.horizon * eff.sequences_per_state(),
        }
        if method.planner is not None and plan_size[method.planner] > MAX_PLAN_SIZE:
            raise ValueError(
                f"{method.planner.value}: sequences × horizon of one plan is "
                f"{plan_size[method.planner]}, above {MAX_PLAN_SIZE}: it would not fit in memory"
            )
        learner = self.learner
        if method.transfers and learner.critic_pretraining and learner.normalize_rewards:
            raise ValueError(
                "learner.critic_pretraining fits the critic to unscaled returns: it cannot be "
                "combined with learner.normalize_rewards"
            )
        fresh = self.transfer.observation_statistics == "fresh"
        if method.transfers and fresh and not learner.normalize_observations:
            raise ValueError(
                "transfer.observation_statistics fresh starts TRPO's observation normaliser "
                "afresh: it needs learner.normalize_observations true"
            )
        rollout = learner.n_steps * learner.n_envs
        if method.learner and 0 < learner.eval_every < rollout:
            # The policy only changes once per rollout: more often would re-measure it.
            raise ValueError(
                f"learner.eval_every {learner.eval_every} is shorter than one rollout "
                f"(n_steps × n_envs = {rollout}); use 0 (never) or at least {rollout}"
            )
        if method.learner and learner.eval_every > 0:
            evaluations = learner.timesteps // learner.eval_every
            if evaluations > MAX_EVALUATIONS:
                raise ValueError(
                    f"learner.eval_every {learner.eval_every} makes {evaluations} evaluations "
                    f"of learner.timesteps {learner.timesteps}; at most {MAX_EVALUATIONS}"
                )
        return self

    @model_validator(mode="after")
    def _int8_on_the_cpu(self) -> ExperimentConfig:
        if self.device == "cuda" and self.dynamics.planning_precision == "int8":
            raise ValueError(
                "dynamics.planning_precision int8 runs on the CPU only; use device cpu or auto"
            )
        return self

    @field_validator("task")
    @classmethod
    def _known_task(cls, value: str, info: ValidationInfo) -> str:
        from mbtrpo.tasks import task_names

        # A stored run may be of a task registered by a module this process has not imported.
        stored = isinstance(info.context, dict) and info.context.get(STORED, False)
        if not stored and value not in task_names():
            raise ValueError(f"unknown task {value!r}; known tasks: {', '.join(task_names())}")
        return value

    @classmethod
    def from_stored(cls, text: str) -> ExperimentConfig:
        """A configuration read back from the ``config`` column of the result store.

        Settings added since the run was stored take their defaults (or, for a setting whose
        default is not what earlier runs did, that earlier value: :data:`_STORED_BEFORE`, e.g.
        ``learner.eval_timing`` reads as ``in-rollout``); the task need not be
        registered in this process; and the rules added since (bounds, cross-field checks) do
        not refuse a run that an earlier version accepted and finished: such a configuration is
        read back as stored, without validation. Raises :class:`ConfigError` when ``text`` is
        not a JSON object of configuration sections.
        """
        try:
            values = json.loads(text)
        except (ValueError, RecursionError):  # RecursionError: nested past Python's stack
            values = None
        if isinstance(values, dict):
            _stored_defaults(values)
            text = json.dumps(values)
        try:
            return cls.model_validate_json(text, context={STORED: True})
        except ValidationError as error:
            problem = describe(error)
        if not isinstance(values, dict) or any(
            name in values and not isinstance(values[name], dict) for name in CONFIG_SECTIONS
        ):
            raise ConfigError(f"stored configuration: {problem}") from None
        return _constructed(cls, values)

    def warnings(self) -> list[str]:
        """One-line warnings about settings that are valid but probably not what was meant."""
        learner = self.learner
        rollout = learner.n_steps * learner.n_envs
        found = []
        if self.method_record.learner and learner.eval_every % rollout:
            found.append(
                f"learner.eval_every {learner.eval_every} is not a multiple of one rollout "
                f"(n_steps × n_envs = {rollout}): the policy only changes at rollout ends, so "
                "evaluations are labelled with the first rollout end past each multiple"
            )
        return found

    @property
    def method_record(self) -> Method:
        """The :class:`~mbtrpo.config.method_table.Method` of ``method``."""
        return method_named(self.method)

    def canonical_json(self) -> str:
        """The full configuration as JSON with sorted keys (stable across runs)."""
        values = self.model_dump(mode="json", warnings=False)  # a stored value, as stored
        return json.dumps(values, sort_keys=True, separators=(",", ":"))

    def unused_sections(self) -> set[str]:
        """Sections that ``method`` never reads (e.g. the learner of a teacher-only method)."""
        return set(CONFIG_SECTIONS - self.method_record.sections)

    def run_id(self) -> str:
        """A short id derived from every setting the method uses: same settings, same id.

        Sections the method never reads are left out, so that (say) a learner setting does not
        split identical teacher-only runs into two.
        """
        unused = self.unused_sections()
        used = {
            k: v for k, v in self.model_dump(mode="json", warnings=False).items() if k not in unused
        }
        used.pop("device")  # where a run executes, not what it computes
        used.pop("artifacts")  # what is kept, not what is computed
        used.pop("checkpoints")  # a continued run computes what an uninterrupted one does
        if not used["task_options"]:  # added after results were first stored
            del used["task_options"]
        for section, key, default in _HASHED_WHEN_CHANGED:
            inner = used.get(section, {})
            if key in inner and inner[key] == default:
                del inner[key]
        canonical = json.dumps(used, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()[:16]


_STORED_BEFORE: tuple[tuple[str, str, Any], ...] = (("learner", "eval_timing", "in-rollout"),)
"""Settings whose default changed when they were added: a stored configuration without the key
was made under the value given here, not under today's default."""


def _stored_defaults(values: dict[str, Any]) -> None:
    """Fill in :data:`_STORED_BEFORE`'s values where a stored configuration lacks the key."""
    for section, key, before in _STORED_BEFORE:
        inner = values.setdefault(section, {})
        if isinstance(inner, dict):
            inner.setdefault(key, before)


def _constructed(model: type[StrictModelT], values: dict[str, Any]) -> StrictModelT:
    """``model`` from ``values`` without validation (stored configurations only), sections
    included; missing keys take their defaults."""
    fields: dict[str, Any] = {}
    for name, field in model.model_fields.items():
        if name not in values:
            continue
        section = field.annotation
        if isinstance(section, type) and issubclass(section, StrictModel):
            fields[name] = _constructed(section, values[name])
        else:
            fields[name] = _as_declared(model, name, values[name])
    return cast(StrictModelT, model.model_construct(**fields))


_ADAPTERS: dict[tuple[type, str], TypeAdapter[Any]] = {}


def _as_declared(model: type[StrictModel], name: str, value: Any) -> Any:
    """``value`` as field ``name`` of ``model`` holds it (a stored list as the tuple the field
    declares), when it has the field's type; else as stored (a value an earlier version took),
    which is dumped without pydantic's serializer warnings (``warnings=False``)."""
    key = (model, name)
    if key not in _ADAPTERS:
        annotation = model.model_fields[name].annotation
        _ADAPTERS[key] = TypeAdapter(Any if annotation is None else annotation)
    try:
        # Strict, from JSON (as stored): a list becomes the declared tuple, but "0.01" stays a
        # string and 512.0 a float, so that no stored value, nor its run id, changes.
        return _ADAPTERS[key].validate_json(json.dumps(value), strict=True)
    except (ValidationError, TypeError, ValueError):
        return value


_HASHED_WHEN_CHANGED: tuple[tuple[str, str, Any], ...] = (
    ("dynamics", "planning_precision", "float32"),
    ("effective_action", "replanning", "pool"),
    ("learner", "n_envs", 1),
    ("learner", "cg_damping", 0.1),
    ("learner", "normalize_rewards", False),
    ("teacher", "label_top_k", 10),
    ("teacher", "label_temperature", 1.0),
    ("transfer", "weight_decay", 0.0),
    ("transfer", "labels", "executed"),
    ("transfer", "dagger_iterations", 0),
    ("transfer", "dagger_rollouts", 2),
    ("transfer", "dagger_action_noise", 0.0),
    ("transfer", "dagger_epochs", None),
    ("transfer", "behaviour_filter", None),
    ("transfer", "observation_statistics", "teacher"),
    *_STORED_BEFORE,
)
"""Settings added after results were first stored: hashed into the run id only when set away
from the value earlier results were made under (their default, or :data:`_STORED_BEFORE`'s),
so that run ids of earlier results stay valid."""
