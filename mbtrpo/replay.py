"""Watching a saved run act: ``mbtrpo evaluate`` and ``mbtrpo render``.

Both load a run with :func:`mbtrpo.artifacts.load_run` and play whole episodes on a fresh
environment: the saved TRPO policy (deterministic by default, ``stochastic`` samples its
Gaussian) or, for a teacher-only method or with ``teacher=True``, the saved teacher: its planner
over the saved model, without fine-tuning. Nothing is written to the result store.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mbtrpo.artifacts import LoadedRun

Actor = Callable[[Any], np.ndarray[Any, Any]]


def actor_of(run: LoadedRun, teacher: bool = False, stochastic: bool = False) -> Actor:
    """The function from an observation to an action that plays ``run``."""
    if run.policy is not None and not teacher:
        policy = run.policy

        def act_policy(observation: Any) -> np.ndarray[Any, Any]:
            normalised = run.normalise(np.asarray(observation, dtype=np.float32)[None])
            action, _ = policy.predict(normalised, deterministic=not stochastic)
            return np.asarray(action[0])

        return act_policy
    if run.planner is None:
        raise ValueError(f"run {run.run_id} ({run.config.method}) has no teacher")
    planner = run.planner

    def act_planner(observation: Any) -> np.ndarray[Any, Any]:
        plan = planner.plan(torch.as_tensor(observation, dtype=torch.float32))
        return np.asarray(plan.action.cpu().numpy())

    return act_planner


def play(
    env: gym.Env[Any, Any],
    act: Actor,
    seed: int,
    on_step: Callable[[], None] | None = None,
) -> float:
    """One episode from ``env.reset(seed=seed)``; returns its summed reward."""
    observation, _ = env.reset(seed=seed)
    total, done = 0.0, False
    if on_step is not None:
        on_step()
    while not done:
        observation, reward, terminated, truncated, _ = env.step(act(observation))
        total += float(reward)
        done = terminated or truncated
        if on_step is not None:
            on_step()
    return total


def evaluate_run(
    run: LoadedRun, episodes: int, seed: int, teacher: bool = False, stochastic: bool = False
) -> list[float]:
    """Returns of ``episodes`` episodes (episode i starts from ``reset(seed=seed + i)``)."""
    act = actor_of(run, teacher, stochastic)
    env = run.task.make_env()
    try:
        return [play(env, act, seed + episode) for episode in range(episodes)]
    finally:
        env.close()


def render_run(
    run: LoadedRun, out: Path, seed: int, teacher: bool = False, stochastic: bool = False
) -> int:
    """Render one episode into ``out`` (``.gif``: every frame, at most 200 kept evenly; ``.png``:
    the last one).

    Returns the number of frames. The task's environment must support
    ``render_mode="rgb_array"``.
    """
    if out.suffix.lower() not in (".gif", ".png"):
        raise ValueError(f"--out {out}: write a .gif (the episode) or a .png (its last frame)")
    from PIL import Image

    act = actor_of(run, teacher, stochastic)
    env = run.task.make_env(render_mode="rgb_array")
    frames: list[Image.Image] = []

    def grab() -> None:
        frame = env.render()
        if frame is None:
            raise ValueError(f"task {run.task.name}: its environment renders no rgb_array")
        frames.append(Image.fromarray(np.asarray(frame, dtype=np.uint8)))

    try:
        play(env, act, seed, grab)
    finally:
        env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    temporary = out.with_name(f".{out.name}.tmp{out.suffix}")
    if out.suffix.lower() == ".png":
        frames[-1].save(temporary)
    else:
        step = -(-len(frames) // 200)  # at most 200 frames: a GIF a browser plays
        kept = frames[::step]
        kept[0].save(temporary, save_all=True, append_images=kept[1:], duration=50, loop=0)
    temporary.replace(out)
    return len(frames)
