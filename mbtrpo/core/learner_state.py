"""The learner's state between two TRPO updates, as plain values, and back.

sb3 keeps what the next rollout continues from on the algorithm object (its counters, the last
observations, the recent episodes), on the normaliser (running statistics, discounted returns),
in the policy and its critic's Adam state, in the process-wide random streams (the policy's
action noise is torch's, the minibatch order numpy's) and in the environments mid-episode
(replayed: :mod:`mbtrpo.core.checkpoint`). :func:`learner_checkpoint` gathers all of it at the
start of a rollout, that is right after an update; :func:`restore_learner` puts it back into a
freshly built :func:`~mbtrpo.core.learner.build_trpo` model, which then continues with
``learn(reset_num_timesteps=False)`` as if never stopped.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from mbtrpo.core.checkpoint import (
    EpisodeRecorder,
    State,
    global_random_state,
    replay,
    set_global_random_state,
)


def _environments(model: OnPolicyAlgorithm) -> tuple[VecNormalize | None, DummyVecEnv]:
    env = model.get_env()
    normaliser = env if isinstance(env, VecNormalize) else None
    inner: VecEnv | None = env.venv if isinstance(env, VecNormalize) else env
    assert isinstance(inner, DummyVecEnv), "build_trpo makes a DummyVecEnv"
    return normaliser, inner


def learner_checkpoint(model: OnPolicyAlgorithm, progress: State) -> State:
    """``model``'s training state right after an update; ``progress``: the evaluating
    callback's own (its evaluations and episodes so far), kept alongside."""
    normaliser, environments = _environments(model)
    assert isinstance(model._last_obs, np.ndarray) and model.ep_info_buffer is not None
    snapshots = []
    for env in environments.envs:
        assert isinstance(env, EpisodeRecorder), "build_trpo wraps each environment"
        snapshots.append(env.snapshot())
    return {
        "num_timesteps": model.num_timesteps,
        "n_updates": model._n_updates,
        "episode_num": model._episode_num,
        "last_obs": torch.from_numpy(model._last_obs.copy()),
        "last_episode_starts": torch.from_numpy(np.asarray(model._last_episode_starts).copy()),
        "ep_info_buffer": [dict(info) for info in model.ep_info_buffer],
        "policy": model.policy.state_dict(),
        "critic_optimizer": model.policy.optimizer.state_dict(),
        "normaliser": None if normaliser is None else _normaliser_state(normaliser),
        "environments": snapshots,
        "global_streams": global_random_state(),
        "progress": progress,
    }


def _normaliser_state(env: VecNormalize) -> State:
    arrays = normaliser_arrays(env)
    arrays["returns"] = np.asarray(env.returns, dtype=np.float64)  # [n_envs], for norm_reward
    return {name: torch.from_numpy(np.array(value)) for name, value in arrays.items()}


def restore_learner(model: OnPolicyAlgorithm, state: State) -> State:
    """Put :func:`learner_checkpoint`'s ``state`` into ``model`` (just built by
    :func:`~mbtrpo.core.learner.build_trpo` with the run's settings, never trained) and return
    the callback's progress. Raises :class:`~mbtrpo.core.checkpoint.ResumeError` when an
    environment replays differently."""
    normaliser, environments = _environments(model)
    for env, snapshot in zip(environments.envs, state["environments"], strict=True):
        assert isinstance(env, EpisodeRecorder)
        replay(env, snapshot)
    environments._reset_seeds()  # the seeds sb3 set for a first reset that never comes
    if normaliser is not None:
        values = {name: tensor.numpy() for name, tensor in state["normaliser"].items()}
        set_normaliser(normaliser, values, "the checkpoint's normaliser")
        normaliser.returns = values["returns"].astype(np.float64)
    model.policy.load_state_dict(state["policy"])
    model.policy.optimizer.load_state_dict(state["critic_optimizer"])
    model.num_timesteps = int(state["num_timesteps"])
    model._n_updates = int(state["n_updates"])
    model._episode_num = int(state["episode_num"])
    model._last_obs = state["last_obs"].numpy().copy()
    model._last_episode_starts = state["last_episode_starts"].numpy().copy()
    buffer: deque[Any] = deque(maxlen=model._stats_window_size)
    buffer.extend(state["ep_info_buffer"])
    model.ep_info_buffer = buffer
    model.ep_success_buffer = deque(maxlen=model._stats_window_size)  # Monitor sets none
    set_global_random_state(state["global_streams"])
    progress: State = state["progress"]
    return progress


def normaliser_arrays(env: VecNormalize) -> dict[str, np.ndarray[Any, Any]]:
    """``env``'s statistics and constants as arrays (what :data:`NORMALISER_FILE` holds)."""
    observations, returns = env.obs_rms, env.ret_rms
    if not isinstance(observations, RunningMeanStd):  # a Dict space: MlpPolicy never has one
        raise TypeError("VecNormalize over a Dict observation space cannot be saved")
    return {
        "obs_mean": np.asarray(observations.mean, dtype=np.float64),  # [S]
        "obs_var": np.asarray(observations.var, dtype=np.float64),  # [S]
        "obs_count": np.asarray(observations.count, dtype=np.float64),
        "ret_mean": np.asarray(returns.mean, dtype=np.float64),  # [] (one return per env step)
        "ret_var": np.asarray(returns.var, dtype=np.float64),
        "ret_count": np.asarray(returns.count, dtype=np.float64),
        "clip_obs": np.asarray(env.clip_obs, dtype=np.float64),
        "clip_reward": np.asarray(env.clip_reward, dtype=np.float64),
        "epsilon": np.asarray(env.epsilon, dtype=np.float64),
        "gamma": np.asarray(env.gamma, dtype=np.float64),
        "norm_obs": np.asarray(env.norm_obs, dtype=np.bool_),
        "norm_reward": np.asarray(env.norm_reward, dtype=np.bool_),
    }


def set_normaliser(env: VecNormalize, values: dict[str, np.ndarray[Any, Any]], source: str) -> None:
    """Set ``env``'s statistics and constants from :func:`normaliser_arrays` ``values``
    (``ValueError`` naming ``source`` when their shapes are not the environment's)."""
    observations, returns = env.obs_rms, env.ret_rms
    assert isinstance(observations, RunningMeanStd)
    if values["obs_mean"].shape != observations.mean.shape or values["obs_var"].shape != (
        observations.var.shape
    ):
        raise ValueError(
            f"{source}: statistics of shape {values['obs_mean'].shape}, "
            f"observations of shape {observations.mean.shape}"
        )
    observations.mean = values["obs_mean"].astype(np.float64)
    observations.var = values["obs_var"].astype(np.float64)
    observations.count = float(values["obs_count"])
    returns.mean = values["ret_mean"].astype(np.float64).reshape(returns.mean.shape)
    returns.var = values["ret_var"].astype(np.float64).reshape(returns.var.shape)
    returns.count = float(values["ret_count"])
    env.clip_obs = float(values["clip_obs"])
    env.clip_reward = float(values["clip_reward"])
    env.epsilon = float(values["epsilon"])
    env.gamma = float(values["gamma"])
    env.norm_obs = bool(values["norm_obs"])
    env.norm_reward = bool(values["norm_reward"])
