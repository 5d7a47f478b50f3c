"""The sections of an experiment's configuration, and the limits every value is checked against.

Each section is a strict model (unknown keys are errors) whose defaults are the paper's
constants: the dynamics model, the two planners, the teacher loop, behaviour cloning (transfer)
and the TRPO learner. :class:`~mbtrpo.config.experiment.ExperimentConfig` holds one of each.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from mbtrpo.config.strict_yaml import Bool, Float, InputError, Int, StrictModel

STORED = "stored"
"""Validation context of a configuration read back from the result store (see
:meth:`ExperimentConfig.from_stored`)."""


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
environment index, and the named streams add offsets (:class:`mbtrpo.run.seeds.Seeds`)."""


def checked_widths(value: tuple[int, ...]) -> tuple[int, ...]:
    """``value``, a network's hidden widths (the model's ``hidden_sizes``, the learner's
    ``net_arch``), if each is in 1..:data:`MAX_WIDTH`; else ValueError."""
    if any(width <= 0 or width > MAX_WIDTH for width in value):
        raise ValueError(f"every hidden width must be in 1..{MAX_WIDTH}")
    return value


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
    faster on some without: see :mod:`mbtrpo.core.planning_model` and BENCHMARKS.md), or ``auto``:
    int8 only where a start-up measurement (under 0.5 s) finds it faster on the CPU at hand,
    float32 on a GPU. The run id holds ``auto``, not its outcome, which depends on the machine;
    the ``runs`` table records the precision that ran. Training is always float32."""

    @field_validator("hidden_sizes")
    @classmethod
    def _positive_widths(cls, value: tuple[int, ...]) -> tuple[int, ...]:
        return checked_widths(value)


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


class CheckpointConfig(StrictModel):
    """When a run saves the state it can be continued from after an interruption
    (:mod:`mbtrpo.run.checkpoints`). Not part of the run id: a continued run computes what an
    uninterrupted one does."""

    enabled: Bool = True
    """Save checkpoints into the result store (deleted once the run is finished)."""
    teacher_epochs: Int = Field(1, gt=0, le=MAX_EPOCHS)
    """Save the teacher's state after every this many epochs (and after its last)."""
    learner_updates: Int = Field(10, gt=0, le=1_000_000)
    """Save the learner's state after every this many TRPO updates."""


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
    label_top_k: Int = Field(10, gt=0, le=MAX_SEQUENCES)
    """k of the ``top-k`` label the planner records in every state it plans: the mean first
    action of its k best sequences by predicted return (``transfer.labels``). Recorded always,
    so that transfer variants with any label share one teacher."""
    label_temperature: Float = Field(1.0, gt=0, le=1e6)
    """τ of the ``weighted`` label, Σ w_i a_i with w ∝ exp((R_i − max R) / (τ · std R)) over
    the sequences evaluated in the state (MPPI's weighting, in units of the returns' spread)."""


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
    weight_decay: Float = Field(0.0, ge=0, le=1)
    """L2 penalty on the clone's weights (Adam ``weight_decay``; Nagabandi et al.: 1e-3)."""
    labels: Literal["executed", "top-k", "weighted"] = "executed"
    """The action each cloned state is labelled with: ``executed``, the action the planner
    executed (the paper's reading: for random shooting the first action of one random sequence,
    mostly that sequence's noise), or a denoised label the planner recorded in the same state
    at no extra model cost: ``top-k``, the mean first action of its ``teacher.label_top_k``
    best sequences, or ``weighted``, the return-weighted mean first action
    (``teacher.label_temperature``)."""
    dagger_iterations: Int = Field(0, ge=0, le=MAX_EPOCHS)
    """DAgger after behaviour cloning (Nagabandi et al.'s MB-MF): each iteration the clone acts
    in the real environment for ``dagger_rollouts`` episodes, the teacher's planner labels every
    state it visits, the pairs join the cloned ones and the clone is fitted again. Their steps
    are real samples and count on every sample axis. 0: behaviour cloning alone."""
    dagger_rollouts: Int = Field(2, gt=0, le=MAX_EVAL_EPISODES)
    """Episodes the clone acts in per DAgger iteration."""
    dagger_action_noise: Float = Field(0.0, ge=0, le=10)
    """Std of the Gaussian noise added to the clone's mean action in DAgger's rollouts."""
    behaviour_filter: dict[str, Float] | None = Field(None, min_length=1)
    """Clone only the transitions of the teacher's finished episodes whose behaviour measures
    (the task's hook, :attr:`mbtrpo.tasks.base.Task.behaviour`) equal these values, among the
    ``samples`` most recent: e.g. ``{large_pothole_side: 1}``, the Pothole episodes that pass
    the largest pothole on the left (the mode-averaging experiment). None: every transition."""
    dagger_epochs: Int | None = Field(None, ge=0, le=MAX_EPOCHS)
    """BC epochs of each DAgger refit (a new fit on all pairs so far, from the same initial
    weights); None: ``epochs``."""
    observation_statistics: Literal["teacher", "fresh"] = "teacher"
    """Where TRPO's observation normaliser starts (with ``learner.normalize_observations``):
    ``teacher``, the statistics of the cloned states, the clone's own inputs, weighted as that
    many observations, so that TRPO's first policy is the clone exactly; ``fresh``, sb3's
    start, as TRPO from scratch has it (mean 0, variance 1), with the clone's weights and log
    std: TRPO's first policy is then the clone's network reading states normalised otherwise,
    and what the report calls the clone (retention, the clone's episodes: the warm-started
    policy before any update) is that policy. On HalfCheetah the teachers run on their backs,
    and their statistics make an upright state an outlier for the learner
    (docs/findings/halfcheetah.md). Needs ``learner.normalize_observations``."""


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
    """When the learner is evaluated (:mod:`mbtrpo.core.learner`). ``after-update``: at the start of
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
        return checked_widths(value)

    def max_evaluations(self) -> int:
        """Evaluations a training run makes at most: at step 0, every ``eval_every`` steps (sb3
        rounds the last rollout up) and at the end; 0 when evaluation is off."""
        if self.eval_every == 0:
            return 0
        return self.timesteps // self.eval_every + 2
