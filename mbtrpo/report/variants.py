"""What a *variant* is: a method with the switches our studies compare as separate curves.

One definition for the summary table, the report's selections and the analysis scripts:

- ``teacher.aggregation`` off (methods with a teacher): the paper's ablation;
- ``learner.critic_pretraining`` on (methods that transfer into a learner);
- ``learner.log_std_init`` away from its default (TRPO from scratch): its initial exploration;
- a learner preset's values (TRPO from scratch, :mod:`mbtrpo.config.presets`): its name in place of
  the log std, which the preset sets;
- ``effective_action.replanning`` (effective-action teachers): the reading of Algorithm 1;
- ``task_options`` away from the task's defaults (a layout, a reward reading, ...);
- the transfer's DAgger, labels and weight decay away from their defaults (methods that
  transfer): ``DAgger 3×2`` (3 iterations of 2 rollouts), ``DAgger noise 0.1``, ``DAgger epochs
  5``, ``labels top-k``, ``weight decay 0.001``. Behaviour cloning alone has no mark. The
  transfer's older settings (``transfer.samples``, ``epochs``, ``log_std``) are no switch: the
  shipped stores set them, and their runs stay the paper's variants (settings of them).

A variant's label is the method's name with each switch away from its default in brackets, for
example ``eff-planner (no aggregation)``, ``trpo (log std 0)`` or ``trpo (zoo-halfcheetah)``.

A *setting* is finer: the whole configuration without the seed, the experiment name, the thread
count, the artefact switch and the sections the method never reads. Runs of one setting differ
only by seed; only they are averaged together (:func:`setting_of`, :func:`distinguishing`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.method_table import PlannerKind
from mbtrpo.config.presets import preset_of
from mbtrpo.config.sections import (
    EffectiveActionConfig,
    LearnerConfig,
    TeacherConfig,
    TransferConfig,
)

IGNORED_KEYS = ("seed", "experiment", "threads", "artifacts")
"""Configuration keys that do not make runs different settings."""

_DEFAULT_AGGREGATION = TeacherConfig().aggregation
_DEFAULT_CRITIC_PRETRAINING = LearnerConfig().critic_pretraining
_DEFAULT_LOG_STD = LearnerConfig().log_std_init
_DEFAULT_REPLANNING = EffectiveActionConfig().replanning
_DEFAULT_TRANSFER = TransferConfig()


@dataclass(frozen=True)
class Variant:
    """A method and its compared switches; a switch the method does not have is None."""

    method: str
    aggregation: bool | None = None
    critic_pretraining: bool | None = None
    log_std_init: float | None = None
    replanning: str | None = None
    task_options: str | None = None
    """The task options set away from their defaults, as words (None: all at default)."""
    learner_preset: str | None = None
    """The learner preset whose values the run's learner holds (None: none)."""
    transfer: str | None = None
    """The transfer's DAgger, labels and weight decay away from their defaults, as words
    (:func:`transfer_in_words`; None: behaviour cloning as by default, or no transfer)."""

    @staticmethod
    def of(config: ExperimentConfig) -> Variant:
        """The variant of a run's configuration."""
        method = config.method_record
        from_scratch = method.learner and not method.transfers
        preset = preset_of(config.learner.model_dump(warnings=False)) if from_scratch else None
        return Variant(
            method=method.name,
            aggregation=config.teacher.aggregation if method.planner is not None else None,
            critic_pretraining=config.learner.critic_pretraining if method.transfers else None,
            log_std_init=config.learner.log_std_init if from_scratch and not preset else None,
            replanning=config.effective_action.replanning
            if method.planner is PlannerKind.EFFECTIVE_ACTION
            else None,
            task_options=options_in_words(config.task_options) or None,
            learner_preset=preset,
            transfer=(transfer_in_words(config.transfer) or None) if method.transfers else None,
        )

    @staticmethod
    def default(method_name: str) -> Variant:
        """The variant of ``method_name`` with every switch at its default."""
        return Variant.of(ExperimentConfig.model_validate({"method": method_name}))

    @property
    def marks(self) -> list[str]:
        """The switches away from their defaults, as words."""
        marks = []
        if self.aggregation is not None and self.aggregation != _DEFAULT_AGGREGATION:
            marks.append("no aggregation" if not self.aggregation else "aggregation")
        if (
            self.critic_pretraining is not None
            and self.critic_pretraining != _DEFAULT_CRITIC_PRETRAINING
        ):
            marks.append(
                "critic pre-training" if self.critic_pretraining else "no critic pre-training"
            )
        if self.learner_preset is not None:
            marks.append(self.learner_preset)
        if self.log_std_init is not None and self.log_std_init != _DEFAULT_LOG_STD:
            marks.append(f"log std {self.log_std_init:g}")
        if self.replanning is not None and self.replanning != _DEFAULT_REPLANNING:
            marks.append(f"{self.replanning} re-planning")
        if self.task_options is not None:
            marks.append(self.task_options)
        if self.transfer is not None:
            marks.append(self.transfer)
        return marks

    @property
    def label(self) -> str:
        """``method`` or ``method (mark, mark)``."""
        marks = self.marks
        return f"{self.method} ({', '.join(marks)})" if marks else self.method


def options_in_words(options: dict[str, Any]) -> str:
    """``{"layout": "offset", "reward": "timed"}`` -> ``"layout offset, reward timed"``; a
    value that is not a plain word (a layout written out) is said as ``custom``."""
    words = []
    for key, value in sorted(options.items()):
        if isinstance(value, bool):
            words.append(key.replace("_", " ") if value else f"no {key.replace('_', ' ')}")
        elif isinstance(value, (int, float)):
            words.append(f"{key.replace('_', ' ')} {value}")
        elif isinstance(value, str):
            words.append(f"{key} {value}")
        else:
            words.append(f"custom {key}")
    return ", ".join(words)


def transfer_in_words(transfer: TransferConfig) -> str:
    """The transfer's switches away from their defaults: ``"DAgger 3×2, labels top-k"``; DAgger's
    rollouts, noise and epochs only where it runs; ``""`` for behaviour cloning by default."""
    words = []
    if transfer.dagger_iterations > 0:
        words.append(f"DAgger {transfer.dagger_iterations}×{transfer.dagger_rollouts}")
        if transfer.dagger_action_noise != _DEFAULT_TRANSFER.dagger_action_noise:
            words.append(f"DAgger noise {transfer.dagger_action_noise:g}")
        if transfer.dagger_epochs != _DEFAULT_TRANSFER.dagger_epochs:
            words.append(f"DAgger epochs {transfer.dagger_epochs}")
    if transfer.labels != _DEFAULT_TRANSFER.labels:
        words.append(f"labels {transfer.labels}")
    if transfer.weight_decay != _DEFAULT_TRANSFER.weight_decay:
        words.append(f"weight decay {transfer.weight_decay:g}")
    if transfer.observation_statistics != _DEFAULT_TRANSFER.observation_statistics:
        words.append(f"{transfer.observation_statistics} statistics")
    if transfer.behaviour_filter:  # cloned from some of the teacher's episodes only
        chosen = ", ".join(f"{k} {v:g}" for k, v in sorted(transfer.behaviour_filter.items()))
        words.append(f"episodes with {chosen}")
    return ", ".join(words)


def setting_of(config: ExperimentConfig) -> dict[str, Any]:
    """The configuration that makes runs comparable: no seed, experiment, threads, unused parts."""
    values = json.loads(config.canonical_json())
    if not values["task_options"]:  # as before task options existed: setting ids stay the same
        del values["task_options"]
    if values["learner"]["eval_timing"] == "in-rollout":  # as before the setting existed
        del values["learner"]["eval_timing"]
    unused = config.unused_sections()
    return {k: v for k, v in values.items() if k not in IGNORED_KEYS and k not in unused}


def setting_id(config: ExperimentConfig) -> str:
    """A short id of :func:`setting_of` (8 hex digits), shown in the report."""
    canonical = json.dumps(setting_of(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:8]


def _flat(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat |= _flat(value, f"{prefix}{key}.")
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def distinguishing(configs: list[ExperimentConfig]) -> list[str]:
    """For settings that share a variant label: each one's settings that differ among them,
    as ``key=value`` text (empty text for a single setting)."""
    flats = [_flat(setting_of(config)) for config in configs]
    keys = sorted({key for flat in flats for key in flat})
    differing = [k for k in keys if len({json.dumps(f.get(k)) for f in flats}) > 1]
    return [", ".join(f"{k}={json.dumps(f.get(k))}" for k in differing) for f in flats]
