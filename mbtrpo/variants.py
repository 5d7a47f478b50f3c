"""What a *variant* is: a method with the switches our studies compare as separate curves.

One definition for the summary table, the report's selections and the analysis scripts:

- ``teacher.aggregation`` off (methods with a teacher): the paper's ablation;
- ``learner.critic_pretraining`` on (methods that transfer into a learner);
- ``learner.log_std_init`` away from its default (TRPO from scratch): its initial exploration.

A variant's label is the method's name with each switch away from its default in brackets, for
example ``eff-planner (no aggregation)`` or ``trpo (log std 0)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from mbtrpo.config import ExperimentConfig, LearnerConfig, TeacherConfig

_DEFAULT_AGGREGATION = TeacherConfig().aggregation
_DEFAULT_CRITIC_PRETRAINING = LearnerConfig().critic_pretraining
_DEFAULT_LOG_STD = LearnerConfig().log_std_init


@dataclass(frozen=True)
class Variant:
    """A method and its compared switches; a switch the method does not have is None."""

    method: str
    aggregation: bool | None = None
    critic_pretraining: bool | None = None
    log_std_init: float | None = None

    @staticmethod
    def of(config: ExperimentConfig) -> Variant:
        """The variant of a run's configuration."""
        method = config.method_record
        return Variant(
            method=method.name,
            aggregation=config.teacher.aggregation if method.planner is not None else None,
            critic_pretraining=config.learner.critic_pretraining if method.transfers else None,
            log_std_init=config.learner.log_std_init
            if method.learner and not method.transfers
            else None,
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
        if self.log_std_init is not None and self.log_std_init != _DEFAULT_LOG_STD:
            marks.append(f"log std {self.log_std_init:g}")
        return marks

    @property
    def label(self) -> str:
        """``method`` or ``method (mark, mark)``."""
        marks = self.marks
        return f"{self.method} ({', '.join(marks)})" if marks else self.method
