"""The model-free learner: sb3-contrib's TRPO, warm-started from the cloned policy.

- :func:`build_trpo` makes TRPO on the task's environment (observations normalised by sb3's
  ``VecNormalize`` unless switched off, rewards too when switched on), with the policy and
  value networks of the config.
- :func:`warm_start` copies the cloned mean network into TRPO's actor and sets its log std; the
  normaliser starts from the statistics the clone was trained on (unless
  ``transfer.observation_statistics`` is ``fresh``). Before any update the TRPO policy's mean
  is then the cloned mean (``tests/test_transfer.py``).
- :func:`pretrain_critic` fits TRPO's value function to the planner's discounted returns.
- :func:`train` runs ``learn()`` with a callback that evaluates the policy every ``eval_every``
  learner steps (before the first update, after the update that passes each multiple, and
  after the last update: ``learner.eval_timing``) and records training episodes.
- :mod:`mbtrpo.core.policy_files` keeps the trained policy on disk without pickles.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch
from sb3_contrib import TRPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize
from torch import Tensor, nn

from mbtrpo.config.sections import LearnerConfig
from mbtrpo.core.checkpoint import EpisodeRecorder, StageCheckpoints, State, restoring
from mbtrpo.core.inheritance import PlayedEpisode, mean_std, model_policy, play_episode
from mbtrpo.core.learner_state import learner_checkpoint, restore_learner
from mbtrpo.core.minibatches import minibatch_epochs
from mbtrpo.core.transfer import NORMALISER_CLIP, NORMALISER_EPSILON, ClonedPolicy
from mbtrpo.tasks.base import Task


def build_trpo(task: Task, config: LearnerConfig, seed: int, log_std_init: float) -> TRPO:
    """TRPO (sb3-contrib) on ``task``'s environment with ``config``'s settings."""

    def make_env() -> gym.Env[Any, Any]:
        # The recorder outside the Monitor: replaying an episode rebuilds the Monitor's sums.
        return EpisodeRecorder(Monitor(task.make_env()))

    env: VecEnv = DummyVecEnv([make_env] * config.n_envs)
    if config.normalize_observations or config.normalize_rewards:
        env = VecNormalize(
            env,
            norm_obs=config.normalize_observations,
            norm_reward=config.normalize_rewards,
            clip_obs=NORMALISER_CLIP,
            epsilon=NORMALISER_EPSILON,
            gamma=config.gamma,
        )
    return TRPO(
        "MlpPolicy",
        env,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        target_kl=config.target_kl,
        n_critic_updates=config.n_critic_updates,
        cg_max_steps=config.cg_max_steps,
        cg_damping=config.cg_damping,
        policy_kwargs={
            "net_arch": {"pi": list(config.net_arch), "vf": list(config.net_arch)},
            "activation_fn": nn.Tanh,
            "log_std_init": log_std_init,
        },
        seed=seed,
        device="cpu",
        verbose=0,
    )


def warm_start(
    model: TRPO, cloned: ClonedPolicy, statistics: Literal["teacher", "fresh"] = "teacher"
) -> None:
    """Make TRPO's initial policy the cloned Gaussian: same mean weights, same log std; with
    ``statistics`` ``teacher`` its observation normaliser too starts from the clone's (so the
    policy is the clone exactly), with ``fresh`` it keeps sb3's start
    (``transfer.observation_statistics``)."""
    policy = model.policy
    policy.mlp_extractor.policy_net.load_state_dict(cloned.policy.latent.state_dict())
    policy.action_net.load_state_dict(cloned.policy.mean_head.state_dict())
    with torch.no_grad():
        policy.log_std.copy_(cloned.policy.log_std)
    env = model.get_env()
    if isinstance(env, VecNormalize) and statistics == "teacher":
        running = env.obs_rms
        assert isinstance(running, RunningMeanStd)
        running.mean = cloned.statistics.mean.double().numpy().copy()
        running.var = cloned.statistics.var.double().numpy().copy()
        running.count = float(cloned.statistics.count)


def normalise_for(model: BaseAlgorithm, observations: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """Observations as ``model``'s policy sees them (through its VecNormalize, if any)."""
    env = model.get_env()
    if isinstance(env, VecNormalize):
        normalised = env.normalize_obs(observations)
        assert isinstance(normalised, np.ndarray)
        return normalised
    return observations


def discounted_returns(rewards: Tensor, episode_ends: Tensor, gamma: float) -> Tensor:
    """Return-to-go Σ_k γ^k r_{t+k} within each episode: ``rewards[N]``, ``episode_ends[N]``.

    An episode still running at the end of the data is cut there (no bootstrap).
    """
    returns = torch.zeros_like(rewards)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        if bool(episode_ends[t]):
            running = 0.0
        running = float(rewards[t]) + gamma * running
        returns[t] = running
    return returns


def pretrain_critic(
    model: TRPO,
    states: Tensor,
    returns: Tensor,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    generator: torch.Generator,
) -> list[float]:
    """Fit TRPO's value function to ``returns[N]`` on raw ``states[N, S]``; loss per epoch."""
    policy = model.policy
    inputs = torch.as_tensor(normalise_for(model, states.numpy()), dtype=torch.float32)
    targets = returns.float()
    parameters = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
    optimizer = torch.optim.Adam(parameters, lr=learning_rate)

    def loss_of(batch: Tensor) -> Tensor:
        values = policy.predict_values(inputs[batch]).squeeze(-1)
        return nn.functional.mse_loss(values, targets[batch])

    losses = list(minibatch_epochs(len(inputs), batch_size, epochs, generator, optimizer, loss_of))
    return losses


@dataclass(frozen=True)
class Evaluation:
    """Evaluation episodes at one point of training, under both protocols: the policy's mean
    action (deterministic) and actions drawn from the policy (stochastic)."""

    learner_samples: int
    return_mean: float
    """Mean return of the deterministic episodes."""
    return_std: float
    episodes: int
    """Episodes per protocol."""
    wall_time_s: float
    """Seconds since training started."""
    stochastic_return_mean: float = math.nan
    """Mean return of as many episodes with actions drawn from the policy."""
    stochastic_return_std: float = math.nan
    real_samples: int = 0
    """Every real step the method had spent: those before TRPO (``train``'s
    ``samples_before``: random data and planner steps) plus ``learner_samples``."""
    played: list[dict[str, Any]] = field(default_factory=list)
    """Each episode as plain values (kept in checkpoints): ``protocol``, ``episode_return``,
    ``length`` and ``behaviour`` (the task's measures as JSON text, or None)."""


@dataclass(frozen=True)
class TrainingEpisode:
    """One episode that TRPO collected while training."""

    learner_samples: int
    episode_return: float
    length: int


@dataclass
class LearnerResult:
    evaluations: list[Evaluation] = field(default_factory=list)
    episodes: list[TrainingEpisode] = field(default_factory=list)
    learner_samples: int = 0


@contextmanager
def seeded_torch(seed: int) -> Iterator[None]:
    """Inside: torch's CPU stream seeded with ``seed``; after: as it was before, so that a
    policy's sampled evaluation leaves training's draws alone (:func:`evaluate`,
    ``mbtrpo evaluate --stochastic``)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def evaluate(
    model: BaseAlgorithm,
    env: gym.Env[Any, Any],
    episodes: int,
    seed: int,
    deterministic: bool = True,
    seed_every_episode: bool = True,
) -> list[float]:
    """Returns of ``episodes`` episodes of ``model``'s policy in ``env``: the policy's mean
    action when ``deterministic``, else actions drawn from the policy with torch's random stream
    seeded by ``seed`` *inside a fork* of it, so that training after the evaluation draws
    exactly what it would have drawn without it.

    Episode i starts from ``env.reset(seed=seed + i)``, as in ``mbtrpo evaluate``; without
    ``seed_every_episode`` (the ``in-rollout`` timing's episodes) only the first reset is
    seeded and the others continue the environment's random stream."""
    played = evaluate_played(model, env, episodes, seed, deterministic, seed_every_episode)
    return [episode.episode_return for episode in played]


def evaluate_played(
    model: BaseAlgorithm,
    env: gym.Env[Any, Any],
    episodes: int,
    seed: int,
    deterministic: bool = True,
    seed_every_episode: bool = True,
    task: Task | None = None,
) -> list[PlayedEpisode]:
    """:func:`evaluate`'s episodes with their lengths and, given ``task``, its behaviour
    measures."""
    if deterministic:
        return _episodes(model, env, episodes, seed, True, seed_every_episode, task)
    with seeded_torch(seed):
        return _episodes(model, env, episodes, seed, False, seed_every_episode, task)


def _episodes(
    model: BaseAlgorithm,
    env: gym.Env[Any, Any],
    episodes: int,
    seed: int,
    deterministic: bool,
    seed_every_episode: bool,
    task: Task | None,
) -> list[PlayedEpisode]:
    played = []
    policy = model_policy(model, deterministic)
    for episode in range(episodes):
        if episode == 0 or seed_every_episode:
            observation, _ = env.reset(seed=seed + episode)
        else:
            observation, _ = env.reset()
        played.append(play_episode(policy, env, observation, task))
    return played


def _as_plain(played: list[PlayedEpisode], protocol: str) -> list[dict[str, Any]]:
    return [
        {
            "protocol": protocol,
            "episode_return": episode.episode_return,
            "length": episode.length,
            "behaviour": episode.behaviour_json(),
            "reached_goal": episode.reached_goal,
        }
        for episode in played
    ]


class _Progress(BaseCallback):
    """Evaluates the policy as ``config.eval_timing`` says and keeps training episodes.

    sb3 calls ``_on_rollout_start`` before each rollout, that is after the previous rollout's
    update, and ``_on_step`` after every vectorised step, inside a rollout (the policy there is
    the one that collects the rollout, updated only at its end). ``after-update`` evaluates in
    the first, ``in-rollout`` (the earlier timing, kept for stored runs) in the second.
    """

    def __init__(
        self,
        task: Task,
        config: LearnerConfig,
        eval_seed: int,
        result: LearnerResult,
        on_evaluation: Callable[[Evaluation], None] | None,
        checkpoints: StageCheckpoints | None,
        resumed: State | None,
        samples_before: int,
    ) -> None:
        super().__init__()
        self.samples_before = samples_before
        self.checkpoints = checkpoints
        self.resumed = resumed
        """The progress a resumed run continues from (None: a run from its start)."""
        self.on_evaluation = on_evaluation
        self.config = config
        self.after_update = config.eval_timing == "after-update"
        self.task = task
        self.eval_env = task.make_env() if config.eval_every > 0 else None
        self.eval_seed = eval_seed
        self.result = result
        self.next_eval = 0
        self.started = time.perf_counter()
        self.elapsed = 0.0
        if resumed is not None:  # read now, inside the restore: a state unfit is the checkpoint's
            self.next_eval = int(resumed["next_eval"])
            self.elapsed = float(resumed["elapsed_s"])  # wall times count from the first start
            result.evaluations = [Evaluation(**e) for e in resumed["evaluations"]]
            result.episodes = [TrainingEpisode(**e) for e in resumed["episodes"]]

    def _evaluate(self) -> None:
        assert self.eval_env is not None
        episodes, seed = self.config.eval_episodes, self.eval_seed
        each, task = self.after_update, self.task
        played = evaluate_played(self.model, self.eval_env, episodes, seed, True, each, task)
        drawn = evaluate_played(self.model, self.eval_env, episodes, seed, False, each, task)
        mean, std = mean_std([episode.episode_return for episode in played])
        drawn_mean, drawn_std = mean_std([episode.episode_return for episode in drawn])
        evaluation = Evaluation(
            learner_samples=self.num_timesteps,
            return_mean=mean,
            return_std=std,
            episodes=episodes,
            wall_time_s=time.perf_counter() - self.started,
            stochastic_return_mean=drawn_mean,
            stochastic_return_std=drawn_std,
            real_samples=self.samples_before + self.num_timesteps,
            played=_as_plain(played, "deterministic") + _as_plain(drawn, "stochastic"),
        )
        self.result.evaluations.append(evaluation)
        if self.on_evaluation is not None:
            self.on_evaluation(evaluation)
        every = self.config.eval_every
        if self.after_update:  # the next multiple of eval_every, wherever rollouts end
            self.next_eval = (self.num_timesteps // every + 1) * every
        else:
            self.next_eval = self.num_timesteps + every

    def _due(self) -> bool:
        return self.eval_env is not None and self.num_timesteps >= self.next_eval

    def _on_training_start(self) -> None:
        self.started = time.perf_counter() - self.elapsed
        if self.resumed is None and self.eval_env is not None:  # else made before the stop
            self._evaluate()

    def _on_rollout_start(self) -> None:
        if self.after_update and self._due():
            self._evaluate()
        rollouts = self.num_timesteps // (self.config.n_steps * self.config.n_envs)
        if self.checkpoints is None or rollouts == 0 or rollouts % self.checkpoints.every:
            return
        if self.resumed is not None and self.num_timesteps == self.resumed["num_timesteps"]:
            return  # the checkpoint this run resumed from
        assert isinstance(self.model, TRPO)
        self.checkpoints.save(learner_checkpoint(self.model, self._progress()))

    def _progress(self) -> State:
        """What this callback has gathered, as plain values (for a checkpoint)."""
        return {
            "num_timesteps": self.num_timesteps,
            "next_eval": self.next_eval,
            "elapsed_s": time.perf_counter() - self.started,
            "evaluations": [dataclasses.asdict(e) for e in self.result.evaluations],
            "episodes": [dataclasses.asdict(e) for e in self.result.episodes],
        }

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            episode = info.get("episode")
            if episode is not None:
                self.result.episodes.append(
                    TrainingEpisode(self.num_timesteps, float(episode["r"]), int(episode["l"]))
                )
        if not self.after_update and self._due():
            self._evaluate()
        return True

    def _on_training_end(self) -> None:
        """After the last update: the final policy, unless an evaluation at this counter was
        already made after that update (the ``after-update`` timing's only case: no update at
        all) or, under ``in-rollout``, inside the last rollout."""
        self.result.learner_samples = self.num_timesteps
        last = self.result.evaluations[-1].learner_samples if self.result.evaluations else -1
        if self.eval_env is not None and last != self.num_timesteps:
            self._evaluate()
        if self.eval_env is not None:
            self.eval_env.close()


def train(
    model: TRPO,
    task: Task,
    config: LearnerConfig,
    eval_seed: int,
    on_evaluation: Callable[[Evaluation], None] | None = None,
    tensorboard_dir: str | None = None,
    checkpoints: StageCheckpoints | None = None,
    samples_before: int = 0,
) -> LearnerResult:
    """Run TRPO for ``config.timesteps`` learner steps, evaluating along the way.

    Every evaluation's episodes start from the same resets (``eval_seed``, ``eval_seed + 1``,
    ...), so that evaluations differ only by the policy. ``samples_before``: the real steps the
    method spent before TRPO (each evaluation's ``real_samples`` adds TRPO's). With
    ``tensorboard_dir``, sb3 logs its training statistics there (``learner_1/``).

    sb3 collects whole rollouts, so the learner's final counter is ``timesteps`` rounded up to
    a multiple of ``n_steps × n_envs``.

    With ``checkpoints``, the training state is saved at the start of every ``every``-th
    rollout (right after an update; :mod:`mbtrpo.core.learner_state`), and a ``resume`` state
    is continued from: ``model`` must then be built as the saved run built it, and the result
    equals the uninterrupted run's.
    """
    result = LearnerResult()
    resumed = None
    resuming = checkpoints is not None and checkpoints.resume is not None
    with restoring("learner") if resuming else nullcontext():
        if checkpoints is not None and checkpoints.resume is not None:
            progress = restore_learner(model, checkpoints.resume)
            resumed = progress | {"num_timesteps": model.num_timesteps}
        callback = _Progress(
            task, config, eval_seed, result, on_evaluation, checkpoints, resumed, samples_before
        )
    if tensorboard_dir is not None:  # sb3's own TensorBoard logging (it draws no random numbers)
        model.tensorboard_log = tensorboard_dir
    else:
        # Without a log folder sb3 makes one of its own in /tmp (SB3-<time>) for every learn()
        # and leaves it there, empty: a logger with no outputs makes none.
        model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(
        total_timesteps=config.timesteps - model.num_timesteps,
        callback=callback,
        tb_log_name="learner",
        reset_num_timesteps=resumed is None,
    )
    return result
