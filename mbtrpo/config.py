"""Typed, validated configuration of one experiment; the paper's constants are the defaults.

A configuration is built from defaults, then a YAML file (``--config``), then CLI flags, then
``--set section.key=value`` overrides. Every field is checked (unknown keys are errors), and any
problem surfaces as a :class:`ConfigError` whose message names the field in one line. What each
method reads is :mod:`mbtrpo.method_table`'s; files are read by :mod:`mbtrpo.strict_yaml`.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Literal, TypeVar, cast

from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator

from mbtrpo.method_table import (
    CONFIG_SECTIONS,
    EFF_PLANNER,
    Method,
    MethodName,
    PlannerKind,
    method_named,
)
from mbtrpo.presets import expand_learner_preset
from mbtrpo.strict_yaml import (
    Bool,
    Float,
    InputError,
    Int,
    StrictModel,
    describe,
    read_yaml_mapping,
    yaml_value,
)

STORED = "stored"
"""Validation context of a configuration read back from the result store (see
:meth:`ExperimentConfig.from_stored`)."""


StrictModelT = TypeVar("StrictModelT", bound=StrictModel)


class ConfigError(InputError):
    """A configuration problem, with a one-line message that names the offending field."""


# Upper bounds: beyond them a run cannot finish on a workstation (memory or days of compute),
# or a library refuses the value. They are far above every value the paper or our sweeps use.
MAX_WIDTH = 4096
"""Hidden layer width (a 4096-wide layer is 16 M weights; the paper uses 500)."""
MAX_LAYERS = 16
MAX_SEQUENCES = 100_000
"""Action sequences per plan or per re-plan (the paper: 400 for random shooting)."""
MAX_HORIZON = 1_000
MAX_PLAN_SIZE = 10_000_000
"""Sequences × horizon of one plan: the sampled actions of one state must fit in memory."""
MAX_REPLANS = 10_000
MAX_EPOCHS = 10_000
MAX_STEPS = 100_000_000
"""Real steps (epochs × steps, random samples, TRPO steps): 10⁸ is weeks of simulation here."""
MAX_BATCH = 1_000_000
MAX_ENVS = 64
MAX_EVALUATIONS = 1_000
"""Learner evaluations per run (``timesteps / eval_every``): each is whole episodes."""
MAX_EVAL_EPISODES = 1_000
MAX_THREADS = 256
MIN_LOG_STD, MAX_LOG_STD = -20.0, 2.0
"""Log standard deviations of the Gaussian policies (σ from 2e-9 to 7.4)."""
SEED_LIMIT = 2**31
"""Seeds stay below 2³¹: sb3 seeds numpy's legacy generator (below 2³²) with the seed plus an
environment index, and the named streams add offsets (:class:`mbtrpo.methods.Seeds`)."""


class DynamicsConfig(StrictModel):
    """The dynamics model f(s, a) = s' − s and its training (Nagabandi et al. 2017)."""

    hidden_sizes: tuple[Int, ...] = Field((500, 500), min_length=1, max_length=MAX_LAYERS)
    """Widths of the hidden ReLU layers."""
    learning_rate: Float = Field(1e-3, gt=0, le=1)
    """Adam step size."""
    batch_size: Int = Field(512, gt=0, le=MAX_BATCH)
    """Minibatch size (transitions)."""
    noise_std: Float = Field(0.01, ge=0, le=10)
    """Std of the zero-mean Gaussian noise on normalised inputs and targets (1% of the data's)."""
    pretrain_epochs: Int = Field(60, ge=0, le=MAX_EPOCHS)
    """Passes over D_rand before the first planning epoch."""
    finetune_epochs: Int = Field(5, ge=0, le=MAX_EPOCHS)
    """Passes over the fine-tuning data after every planning epoch."""
    planning_precision: Literal["float32", "int8", "auto"] = "float32"
    """Arithmetic of the model inside the planners: ``float32``, or ``int8`` hidden-to-hidden
    layers (CPU only; an approximation, about twice as fast on CPUs with AVX-512 VNNI and no
    faster on some without: see :mod:`mbtrpo.planning_model` and BENCHMARKS.md), or ``auto``:
    int8 only where a start-up measurement (under 0.5 s) finds it faster on the CPU at hand,
    float32 on a GPU. The run id holds ``auto``, not its outcome, which depends on the machine;
    the ``runs`` table records the precision that ran. Training is always float32."""

    @field_validator("hidden_sizes")
    @classmethod
    def _positive_widths(cls, value: tuple[int, ...]) -> tuple[int, ...]:
        if any(width <= 0 or width > MAX_WIDTH for width in value):
            raise ValueError(f"every hidden width must be in 1..{MAX_WIDTH}")
        return value


class RandomShootingConfig(StrictModel):
    """The random-shooting MPC planner of Nagabandi et al. (2017)."""

    num_sequences: Int = Field(400, gt=0, le=MAX_SEQUENCES)
    """K: action sequences sampled per real step."""
    horizon: Int = Field(10, gt=0, le=MAX_HORIZON)
    """H: length of each action sequence."""


class EffectiveActionConfig(StrictModel):
    """The effective-action planner (the paper's Algorithm 1)."""

    initial_sequences: Int = Field(100, gt=0, le=MAX_SEQUENCES)
    """K: sequences in the first plan of every real step."""
    added_sequences: Int = Field(10, gt=0, le=MAX_SEQUENCES)
    """v: new sequences added at each re-plan."""
    max_replans: Int = Field(30, ge=0, le=MAX_REPLANS)
    """Y: re-plans allowed in one state before the best action seen is executed."""
    replanning: Literal["pool", "fresh"] = "pool"
    """How Algorithm 1 re-plans (the paper can be read both ways): ``pool``, one growing pool
    (re-plan i chooses among the first K + i·v sequences; the prose's reading), or ``fresh``,
    line 14 read literally (re-plan i draws a new set of K + i·v sequences and tests Equation 5
    on that set's best; the best sequence of all sets is applied after Y re-plans)."""
    horizon: Int = Field(10, gt=0, le=MAX_HORIZON)
    """H: length of each action sequence."""

    def sequences_per_state(self) -> int:
        """Sequences drawn in one state: the pool (K + Y·v), or all Y + 1 fresh sets."""
        k, v, y = self.initial_sequences, self.added_sequences, self.max_replans
        if self.replanning == "pool":
            return k + y * v
        return (y + 1) * k + v * y * (y + 1) // 2


class TeacherConfig(StrictModel):
    """The model-based teacher loop."""

    epochs: Int = Field(30, ge=0, le=MAX_EPOCHS)
    """Planning epochs; each is ``steps_per_epoch`` real MPC steps followed by fine-tuning."""
    steps_per_epoch: Int = Field(512, gt=0, le=MAX_STEPS)
    """Real steps per epoch (the paper: 512)."""
    pretrain_samples: Int | None = Field(None, ge=0, le=MAX_STEPS)
    """Size of D_rand; None takes the task's default (Pothole: 3000)."""
    aggregation: Bool = True
    """Fine-tune on D_rand ∪ D_RL (True) or on D_RL alone (False, the paper's ablation)."""


class TransferConfig(StrictModel):
    """Behaviour cloning of the planner's transitions into a Gaussian policy (Equation 4)."""

    samples: Int | None = Field(None, gt=0, le=MAX_STEPS)
    """Transitions of D_RL cloned (the most recent ones); None takes the task's default
    (Pothole: 10,000; HalfCheetah: 100,000), capped at the size of D_RL."""
    epochs: Int = Field(30, ge=0, le=MAX_EPOCHS)
    """Passes of minibatch SGD (Adam) over the cloned transitions."""
    batch_size: Int = Field(256, gt=0, le=MAX_BATCH)
    learning_rate: Float = Field(1e-3, gt=0, le=1)
    validation_fraction: Float = Field(0.1, ge=0, lt=1)
    """Share of the cloned transitions held out to measure the validation loss."""
    log_std: Float = Field(-1.0, ge=MIN_LOG_STD, le=MAX_LOG_STD)
    """Fixed log standard deviation of the cloned Gaussian policy (per action dimension)."""


class LearnerConfig(StrictModel):
    """The model-free TRPO learner (sb3-contrib), its warm start and its evaluation."""

    timesteps: Int = Field(100_000, ge=0, le=MAX_STEPS)
    """Real environment steps of TRPO training (the learner's own counter)."""
    n_steps: Int = Field(2048, gt=1, le=MAX_STEPS)
    """Rollout length per TRPO update and per environment (a rollout is n_steps × n_envs)."""
    n_envs: Int = Field(1, gt=0, le=MAX_ENVS)
    """Environments stepped together (sb3 ``DummyVecEnv``), so that the policy runs on batches
    of observations; env i is seeded ``seed + i``."""
    batch_size: Int = Field(128, gt=0, le=MAX_BATCH)
    """Minibatch size of the critic updates."""
    gamma: Float = Field(0.99, gt=0, le=1)
    gae_lambda: Float = Field(0.95, ge=0, le=1)
    learning_rate: Float = Field(1e-3, gt=0, le=1)
    """Critic learning rate (TRPO's policy step is set by target_kl)."""
    target_kl: Float = Field(0.01, gt=0, le=1)
    n_critic_updates: Int = Field(10, gt=0, le=MAX_EPOCHS)
    cg_max_steps: Int = Field(15, gt=0, le=MAX_EPOCHS)
    cg_damping: Float = Field(0.1, gt=0, le=100)
    """Damping added to the Fisher-vector products of the conjugate gradient (sb3-contrib's
    default)."""
    net_arch: tuple[Int, ...] = Field((64, 64), min_length=1, max_length=MAX_LAYERS)
    """Hidden widths (tanh) of the policy and of the value network; BC clones into the policy."""
    log_std_init: Float = Field(-1.0, ge=MIN_LOG_STD, le=MAX_LOG_STD)
    """Initial log std of TRPO from scratch (warm starts use ``transfer.log_std``). The default
    equals ``transfer.log_std`` so that TRPO from scratch explores as much as a warm start:
    on HalfCheetah the initial std alone separates the curves (README)."""
    normalize_observations: Bool = True
    """Normalise observations with running statistics (sb3 VecNormalize); warm starts begin
    from the statistics of the cloned states."""
    normalize_rewards: Bool = False
    """Also scale TRPO's training rewards by a running std of the discounted return (sb3
    VecNormalize ``norm_reward``, as rl-baselines3-zoo's ``normalize: true``); evaluations and
    recorded returns stay in the task's units."""
    critic_pretraining: Bool = False
    """Before TRPO, fit the value function to the discounted returns of the planner's
    episodes, so that a random critic does not spoil the first updates of a warm start."""
    critic_pretrain_epochs: Int = Field(20, ge=0, le=MAX_EPOCHS)
    eval_every: Int = Field(10_240, ge=0, le=MAX_STEPS)
    """Evaluation every this many learner steps (and at step 0 and after the last update); 0:
    never. Best a multiple of ``n_steps × n_envs`` (the default: five rollouts of 2048), since
    the policy only changes at rollout ends (:meth:`ExperimentConfig.warnings`)."""
    eval_episodes: Int = Field(5, gt=0, le=MAX_EVAL_EPISODES)
    """Episodes per evaluation (per protocol: deterministic and stochastic)."""
    eval_timing: Literal["after-update", "in-rollout"] = "after-update"
    """When the learner is evaluated (:mod:`mbtrpo.learner`). ``after-update``: at the start of
    the first rollout at or past each multiple of ``eval_every``, so that an evaluation labelled
    s learner samples scores the policy trained on exactly s samples, and always once after the
    last update (the policy that is saved); episode i starts from ``reset(seed=seed + i)``, as
    in ``mbtrpo evaluate``. ``in-rollout``: the timing of every run stored before this setting
    existed (a stored configuration without it reads as ``in-rollout``): inside the rollout that
    passes the point, before that rollout's update, so the policy scored is up to one rollout
    older than its label, and no evaluation after the last update when the last point fell on
    the final step."""

    @field_validator("net_arch")
    @classmethod
    def _positive_widths(cls, value: tuple[int, ...]) -> tuple[int, ...]:
        if any(width <= 0 or width > MAX_WIDTH for width in value):
            raise ValueError(f"every hidden width must be in 1..{MAX_WIDTH}")
        return value

    def max_evaluations(self) -> int:
        """Evaluations a training run makes at most: at step 0, every ``eval_every`` steps (sb3
        rounds the last rollout up) and at the end; 0 when evaluation is off."""
        if self.eval_every == 0:
            return 0
        return self.timesteps // self.eval_every + 2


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
    (:mod:`mbtrpo.artifacts`). Not part of the run id: it changes what is kept, not the run."""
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
        except ValueError:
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
        """The :class:`~mbtrpo.method_table.Method` of ``method``."""
        return method_named(self.method)

    def canonical_json(self) -> str:
        """The full configuration as JSON with sorted keys (stable across runs)."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))

    def unused_sections(self) -> set[str]:
        """Sections that ``method`` never reads (e.g. the learner of a teacher-only method)."""
        return set(CONFIG_SECTIONS - self.method_record.sections)

    def run_id(self) -> str:
        """A short id derived from every setting the method uses: same settings, same id.

        Sections the method never reads are left out, so that (say) a learner setting does not
        split identical teacher-only runs into two.
        """
        used = {
            k: v for k, v in self.model_dump(mode="json").items() if k not in self.unused_sections()
        }
        used.pop("device")  # where a run executes, not what it computes
        used.pop("artifacts")  # what is kept, not what is computed
        if not used["task_options"]:  # added after results were first stored
            del used["task_options"]
        for section, key, default in _HASHED_WHEN_CHANGED:
            if used.get(section, {}).get(key) == default:
                del used[section][key]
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
            fields[name] = values[name]
    return cast(StrictModelT, model.model_construct(**fields))


_HASHED_WHEN_CHANGED: tuple[tuple[str, str, Any], ...] = (
    ("dynamics", "planning_precision", "float32"),
    ("effective_action", "replanning", "pool"),
    ("learner", "n_envs", 1),
    ("learner", "cg_damping", 0.1),
    ("learner", "normalize_rewards", False),
    *_STORED_BEFORE,
)
"""Settings added after results were first stored: hashed into the run id only when set away
from the value earlier results were made under (their default, or :data:`_STORED_BEFORE`'s),
so that run ids of earlier results stay valid."""


def _merge(target: dict[str, Any], key: str, value: Any) -> None:
    """``target[key] = value``, but a mapping merges into a mapping already there (deeply)."""
    existing = target.get(key)
    if isinstance(value, dict) and isinstance(existing, dict):
        for inner_key, inner_value in value.items():
            _merge(existing, str(inner_key), inner_value)
    else:
        target[key] = value


def _set_nested(values: dict[str, Any], dotted_key: str, value: Any) -> None:
    """Set ``values[a][b] = value`` for ``dotted_key == "a.b"``, creating sections; a mapping
    value merges into the section (``teacher={epochs: 2}`` keeps the other teacher keys)."""
    *sections, key = dotted_key.split(".")
    if not key or any(not section for section in sections):
        raise ConfigError(f"{dotted_key}: not a key")
    target = values
    for section in sections:
        existing = target.setdefault(section, {})
        if not isinstance(existing, dict):
            raise ConfigError(f"{dotted_key}: {section} is not a section")
        target = existing
    _merge(target, key, value)


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` from ``--set``; the value is YAML (``5``, ``true``, ``[1, 2]``)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected key=value")
    if not key.isprintable():  # a newline in a key would split the one-line error it gets
        raise ConfigError(f"--set {text!r}: a key has no control characters")
    try:
        value = yaml_value(raw) if raw.strip() else ""
    except InputError as error:
        raise ConfigError(f"--set {text!r}: {error}") from None
    return key.strip(), value


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping of configuration values; problems raise :class:`ConfigError`."""
    return read_yaml_mapping(path, "config file", ConfigError)


def build_config(
    file_values: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
    assignments: list[tuple[str, Any]] | None = None,
) -> ExperimentConfig:
    """Defaults < ``file_values`` < ``overrides`` (dotted keys) < ``assignments`` (dotted keys).

    ``learner.preset`` then fills in the learner keys that none of them set
    (:mod:`mbtrpo.presets`)."""
    values: dict[str, Any] = json.loads(json.dumps(file_values or {}, default=str))
    for key, value in (overrides or {}).items():
        _set_nested(values, key, value)
    for key, value in assignments or []:
        _set_nested(values, key, value)
    try:
        expand_learner_preset(values)  # explicit values, before validation: see mbtrpo.presets
    except ValueError as error:
        raise ConfigError(str(error)) from None
    try:
        return ExperimentConfig.model_validate(values)
    except ValidationError as error:
        raise ConfigError(describe(error)) from None


def build_from_base(
    base: dict[str, Any],
    overrides: dict[str, Any],
    assignments: list[tuple[str, Any]] | None = None,
) -> ExperimentConfig:
    """:func:`build_config` where ``base`` may mix nested sections and dotted keys.

    Precedence: nested values of ``base`` < its dotted keys < ``overrides`` < ``assignments``.
    """
    nested = {key: value for key, value in base.items() if "." not in key}
    dotted = {key: value for key, value in base.items() if "." in key}
    return build_config(nested, {**dotted, **overrides}, assignments)
