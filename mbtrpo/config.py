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
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator

from mbtrpo.method_table import CONFIG_SECTIONS, EFF_PLANNER, Method, MethodName, method_named
from mbtrpo.strict_yaml import InputError, StrictModel, describe, read_yaml_mapping

STORED = "stored"
"""Validation context of a configuration read back from the result store (see
:meth:`ExperimentConfig.from_stored`)."""


class ConfigError(InputError):
    """A configuration problem, with a one-line message that names the offending field."""


class DynamicsConfig(StrictModel):
    """The dynamics model f(s, a) = s' − s and its training (Nagabandi et al. 2017)."""

    hidden_sizes: tuple[int, ...] = Field((500, 500), min_length=1)
    """Widths of the hidden ReLU layers."""
    learning_rate: float = Field(1e-3, gt=0)
    """Adam step size."""
    batch_size: int = Field(512, gt=0)
    """Minibatch size (transitions)."""
    noise_std: float = Field(0.01, ge=0)
    """Std of the zero-mean Gaussian noise on normalised inputs and targets (1% of the data's)."""
    pretrain_epochs: int = Field(60, ge=0)
    """Passes over D_rand before the first planning epoch."""
    finetune_epochs: int = Field(5, ge=0)
    """Passes over the fine-tuning data after every planning epoch."""
    planning_precision: Literal["float32", "int8"] = "float32"
    """Arithmetic of the model inside the planners: ``float32``, or ``int8`` hidden-to-hidden
    layers (CPU only; about twice as fast here, an approximation: see
    :mod:`mbtrpo.planning_model` and BENCHMARKS.md). Training is always float32."""

    @field_validator("hidden_sizes")
    @classmethod
    def _positive_widths(cls, value: tuple[int, ...]) -> tuple[int, ...]:
        if any(width <= 0 for width in value):
            raise ValueError("every hidden width must be > 0")
        return value


class RandomShootingConfig(StrictModel):
    """The random-shooting MPC planner of Nagabandi et al. (2017)."""

    num_sequences: int = Field(400, gt=0)
    """K: action sequences sampled per real step."""
    horizon: int = Field(10, gt=0)
    """H: length of each action sequence."""


class EffectiveActionConfig(StrictModel):
    """The effective-action planner (the paper's Algorithm 1)."""

    initial_sequences: int = Field(100, gt=0)
    """K: sequences in the first plan of every real step."""
    added_sequences: int = Field(10, gt=0)
    """v: new sequences added at each re-plan."""
    max_replans: int = Field(30, ge=0)
    """Y: re-plans allowed in one state before the best action seen is executed."""
    horizon: int = Field(10, gt=0)
    """H: length of each action sequence."""


class TeacherConfig(StrictModel):
    """The model-based teacher loop."""

    epochs: int = Field(30, ge=0)
    """Planning epochs; each is ``steps_per_epoch`` real MPC steps followed by fine-tuning."""
    steps_per_epoch: int = Field(512, gt=0)
    """Real steps per epoch (the paper: 512)."""
    pretrain_samples: int | None = Field(None, ge=0)
    """Size of D_rand; None takes the task's default (Pothole: 3000)."""
    aggregation: bool = True
    """Fine-tune on D_rand ∪ D_RL (True) or on D_RL alone (False, the paper's ablation)."""


class TransferConfig(StrictModel):
    """Behaviour cloning of the planner's transitions into a Gaussian policy (Equation 4)."""

    samples: int | None = Field(None, gt=0)
    """Transitions of D_RL cloned (the most recent ones); None takes the task's default
    (Pothole: 10,000; HalfCheetah: 100,000), capped at the size of D_RL."""
    epochs: int = Field(30, ge=0)
    """Passes of minibatch SGD (Adam) over the cloned transitions."""
    batch_size: int = Field(256, gt=0)
    learning_rate: float = Field(1e-3, gt=0)
    validation_fraction: float = Field(0.1, ge=0, lt=1)
    """Share of the cloned transitions held out to measure the validation loss."""
    log_std: float = -1.0
    """Fixed log standard deviation of the cloned Gaussian policy (per action dimension)."""


class LearnerConfig(StrictModel):
    """The model-free TRPO learner (sb3-contrib), its warm start and its evaluation."""

    timesteps: int = Field(100_000, ge=0)
    """Real environment steps of TRPO training (the learner's own counter)."""
    n_steps: int = Field(2048, gt=1)
    """Rollout length per TRPO update and per environment (a rollout is n_steps × n_envs)."""
    n_envs: int = Field(1, gt=0)
    """Environments stepped together (sb3 ``DummyVecEnv``), so that the policy runs on batches
    of observations; env i is seeded ``seed + i``."""
    batch_size: int = Field(128, gt=0)
    """Minibatch size of the critic updates."""
    gamma: float = Field(0.99, gt=0, le=1)
    gae_lambda: float = Field(0.95, ge=0, le=1)
    learning_rate: float = Field(1e-3, gt=0)
    """Critic learning rate (TRPO's policy step is set by target_kl)."""
    target_kl: float = Field(0.01, gt=0)
    n_critic_updates: int = Field(10, gt=0)
    cg_max_steps: int = Field(15, gt=0)
    net_arch: tuple[int, ...] = Field((64, 64), min_length=1)
    """Hidden widths (tanh) of the policy and of the value network; BC clones into the policy."""
    log_std_init: float = -1.0
    """Initial log std of TRPO from scratch (warm starts use ``transfer.log_std``). The default
    equals ``transfer.log_std`` so that TRPO from scratch explores as much as a warm start:
    on HalfCheetah the initial std alone separates the curves (README)."""
    normalize_observations: bool = True
    """Normalise observations with running statistics (sb3 VecNormalize); warm starts begin
    from the statistics of the cloned states."""
    critic_pretraining: bool = False
    """Before TRPO, fit the value function to the discounted returns of the planner's
    episodes, so that a random critic does not spoil the first updates of a warm start."""
    critic_pretrain_epochs: int = Field(20, ge=0)
    eval_every: int = Field(10_000, ge=0)
    """Deterministic evaluation every this many learner steps (and at step 0); 0: never."""
    eval_episodes: int = Field(5, gt=0)
    """Episodes per evaluation."""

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
    method: MethodName = EFF_PLANNER.name
    """A teacher alone (``rs-planner``, ``eff-planner``) or a learner (``trpo`` from scratch,
    ``mbmf``: random-shooting teacher -> BC -> TRPO, ``mbtrpo``: effective-action teacher ->
    BC -> TRPO)."""
    seed: int = Field(0, ge=0)
    """Seeds the environment, the random data, the model initialisation and the planner."""
    threads: int = Field(1, gt=0)
    """torch CPU threads of this run (1 suits one-CPU sweep trials)."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """Where the dynamics model trains and the planners run: ``auto`` takes CUDA when torch sees
    a GPU (and the CPU for int8 planning). The TRPO learner always runs on the CPU, which suits
    its small MLPs. Not part of the run id: it changes float rounding, not the experiment."""
    dynamics: DynamicsConfig = DynamicsConfig()
    random_shooting: RandomShootingConfig = RandomShootingConfig()
    effective_action: EffectiveActionConfig = EffectiveActionConfig()
    teacher: TeacherConfig = TeacherConfig()
    transfer: TransferConfig = TransferConfig()
    learner: LearnerConfig = LearnerConfig()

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

        Settings added since the run was stored take their defaults; the task need not be
        registered in this process. Raises :class:`ConfigError` when ``text`` does not validate.
        """
        try:
            return cls.model_validate_json(text, context={STORED: True})
        except ValidationError as error:
            raise ConfigError(f"stored configuration: {describe(error)}") from None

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
        for section, key, default in _HASHED_WHEN_CHANGED:
            if used.get(section, {}).get(key) == default:
                del used[section][key]
        canonical = json.dumps(used, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()[:16]


_HASHED_WHEN_CHANGED: tuple[tuple[str, str, Any], ...] = (
    ("dynamics", "planning_precision", "float32"),
    ("learner", "n_envs", 1),
)
"""Settings added after results were first stored: hashed into the run id only when set away
from their default, so that run ids of earlier results stay valid."""


def _set_nested(values: dict[str, Any], dotted_key: str, value: Any) -> None:
    """Set ``values[a][b] = value`` for ``dotted_key == "a.b"``, creating sections."""
    *sections, key = dotted_key.split(".")
    target = values
    for section in sections:
        existing = target.setdefault(section, {})
        if not isinstance(existing, dict):
            raise ConfigError(f"{dotted_key}: {section} is not a section")
        target = existing
    target[key] = value


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` from ``--set``; the value is YAML (``5``, ``true``, ``[1, 2]``)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected key=value")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.strip(), value


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping of configuration values; problems raise :class:`ConfigError`."""
    return read_yaml_mapping(path, "config file", ConfigError)


def build_config(
    file_values: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
    assignments: list[tuple[str, Any]] | None = None,
) -> ExperimentConfig:
    """Defaults < ``file_values`` < ``overrides`` (dotted keys) < ``assignments`` (dotted keys)."""
    values: dict[str, Any] = json.loads(json.dumps(file_values or {}, default=str))
    for key, value in (overrides or {}).items():
        _set_nested(values, key, value)
    for key, value in assignments or []:
        _set_nested(values, key, value)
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
