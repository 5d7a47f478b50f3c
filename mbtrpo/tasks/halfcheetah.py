"""The HalfCheetah task: gymnasium's ``HalfCheetah-v5`` with its reward restated for planners.

HalfCheetah-v5 rewards ``(x_after − x_before) / dt − 0.1·‖a‖²`` (forward velocity minus the
control cost), but its observation leaves out the x position, so that reward is not a function of
(state, action, next state). :class:`ForwardVelocityObservation` appends the step's forward
velocity, ``info["x_velocity"]``, to the observation (18 entries instead of 17; 0 after a reset).
Dynamics and reward are HalfCheetah-v5's own; the batched reward then is exactly

    r = next_state[:, 17] − 0.1 · ‖action‖²

and agrees with the environment's to float32 precision (``tests/test_halfcheetah.py``).

The observation is HalfCheetah-v5's ``qpos[1:]`` then ``qvel`` (the x position left out), so
entry 0 is the torso's height ``rootz`` and entry 1 its pitch ``rooty``.
:func:`halfcheetah_behaviour` describes an episode by its forward speed and pitch
(``tests/test_behaviour.py`` checks the indices against the simulator's ``qpos``), and
:func:`halfcheetah_gait` names the gait an episode shows from those measures (upright,
nose-down, on its back, standing still, ...), so that the report counts how learners end.
One task option, :class:`HalfCheetahOptions`' ``flip_penalty``, penalises the planners'
predicted steps on its back (the planners' reward alone: the environment is unchanged).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from mbtrpo.config.strict_yaml import Float, StrictModel
from mbtrpo.environments import HALFCHEETAH_ENV_ID
from mbtrpo.tasks.base import Task
from mbtrpo.types import BatchedReward

if TYPE_CHECKING:
    from torch import Tensor

ENV_ID = HALFCHEETAH_ENV_ID
CONTROL_COST_WEIGHT = 0.1
FORWARD_REWARD_WEIGHT = 1.0
VELOCITY_INDEX = 17
PITCH_INDEX = 1
"""Observation entry of the torso's pitch ``rooty`` (rad, 0 upright): ``qpos[2]`` of the model."""

Obs = NDArray[np.float64]


class ForwardVelocityObservation(gym.Wrapper[Obs, Any, Obs, Any]):
    """Append the last step's forward velocity (m/s) to HalfCheetah's observation."""

    def __init__(self, env: gym.Env[Obs, Any]) -> None:
        super().__init__(env)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box) and space.shape == (17,)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(18,), dtype=np.float64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        observation, info = self.env.reset(seed=seed, options=options)
        return np.append(observation, 0.0), info

    def step(self, action: Any) -> tuple[Obs, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        return (
            np.append(observation, info["x_velocity"]),
            float(reward),
            terminated,
            truncated,
            info,
        )


def make_halfcheetah_env(**kwargs: Any) -> gym.Env[Obs, Any]:
    """HalfCheetah-v5 (time limit 1000 steps) with the forward velocity observed.

    Rendered as images (``rgb_array``, ``depth_array``) without a camera chosen (``camera_id``,
    ``camera_name`` or ``default_camera_config``), it films through the model's ``track``
    camera, which follows the body's centre of mass: gymnasium 1.4's default free camera stays
    where the cheetah started, which a policy that runs leaves within a second."""
    chosen = {"camera_id", "camera_name", "default_camera_config"} & set(kwargs)
    if kwargs.get("render_mode") in ("rgb_array", "depth_array") and not chosen:
        kwargs["camera_name"] = "track"
    return ForwardVelocityObservation(gym.make("HalfCheetah-v5", **kwargs))


def halfcheetah_reward(state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
    """Forward velocity of the step minus the control cost: [B, 18], [B, 6], [B, 18] -> [B]."""
    control_cost = CONTROL_COST_WEIGHT * (action**2).sum(dim=-1)
    reward: Tensor = FORWARD_REWARD_WEIGHT * next_state[:, VELOCITY_INDEX] - control_cost
    return reward


def halfcheetah_behaviour(states: Tensor, actions: Tensor, next_states: Tensor) -> dict[str, float]:
    """How the cheetah moved in one episode, from its T transitions ([T, 18], [T, 6], [T, 18]).

    - ``forward_speed``: mean of ``next_states[:, 17]``, the step's x velocity (m/s; the
      episode's distance over its duration);
    - ``pitch``: mean of ``next_states[:, 1]``, the torso's angle ``rooty`` (rad; 0 upright,
      its sign MuJoCo's rotation about the y axis). The hinge is unbounded, so a cheetah that
      rolls over adds 2π per full turn;
    - ``flipped_fraction``: share of the steps with the torso more than π/2 from upright, the
      angle taken modulo 2π (so that a full roll that lands upright counts as upright again).
    """
    pitch = next_states[:, PITCH_INDEX].double()
    # Wrapped into [-π, π): ``%`` takes the sign of the divisor, so this holds for negative angles.
    wrapped = (pitch + math.pi) % (2 * math.pi) - math.pi
    return {
        "forward_speed": next_states[:, VELOCITY_INDEX].double().mean().item(),
        "pitch": pitch.mean().item(),
        "flipped_fraction": (wrapped.abs() > math.pi / 2).double().mean().item(),
    }


FLIPPED, PART_FLIPPED, STILL, BACKWARD, NOSE_DOWN, NOSE_UP, UPRIGHT = (
    "flipped",
    "part-flipped",
    "still",
    "backward",
    "nose-down",
    "nose-up",
    "upright",
)
GAITS = (UPRIGHT, NOSE_DOWN, NOSE_UP, PART_FLIPPED, FLIPPED, BACKWARD, STILL)
"""HalfCheetah's gaits, in the report's order (:func:`halfcheetah_gait`)."""
STILL_SPEED = 0.5
"""m/s: an episode slower than this (either way) is standing still. Upright runs of TRPO from
scratch reach 4–5 m/s and the on-its-back gait about 2 m/s; a clone that explains little of its
labels stays within ±0.02 m/s."""
TILT = 0.7
"""rad (40°): an episode whose mean pitch is further than this from level runs nose-down (a
positive pitch: MuJoCo's rotation about y lowers the head) or nose-up. An upright runner leans
0.0–0.45 rad; the nose-down gait of ``data/cheetah-fig9-10`` seed 4 holds 1.05–1.15 rad.
The episode's mean pitch is wrapped, not each step's (the stored measure is the mean of the
unbounded hinge angle): an episode on its back for part of its steps is ``part-flipped`` for
that reason, before its pitch is read; one that rolls over in a full turn and lands upright
early may still read as nose-up or nose-down (none of the shipped learners' last evaluations
does)."""
PART_FLIPPED_FRACTION = 0.08
"""An episode on its back for more than this share of its steps, but not more than half, is
``part-flipped``: turned over (or righted) during the episode. The steps on its back move the
mean pitch by up to this share · π, on top of an upright runner's lean of up to 0.45 rad: at
0.08 the two stay under :data:`TILT` (0.45 + 0.25 = 0.70), so the pitch still tells a nose-down
gait; above it the mean mixes two gaits. Of the shipped learners' last evaluations one episode
is such (MB-TRPO, top-k labels, seed 1: 37% of its steps on its back, mean pitch 1.58 rad);
earlier evaluations hold more (13.6% on its back at a mean pitch of 1.04 rad: nose-down by the
pitch alone)."""


def halfcheetah_gait(measures: Mapping[str, float]) -> str | None:
    """The gait of one episode from :func:`halfcheetah_behaviour`'s measures, the first that
    holds of: ``flipped`` (more than half its steps more than π/2 from upright: on its back),
    ``part-flipped`` (more than :data:`PART_FLIPPED_FRACTION` of them), ``still`` (|forward
    speed| < :data:`STILL_SPEED`), ``backward`` (forward speed below −:data:`STILL_SPEED`),
    ``nose-down`` / ``nose-up`` (mean pitch, taken modulo 2π, beyond ±:data:`TILT`),
    ``upright``. None when a measure is missing or NaN."""
    values = [measures.get(key, math.nan) for key in ("flipped_fraction", "forward_speed", "pitch")]
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        return None
    flipped, speed, pitch = (float(v) for v in values)
    if flipped > 0.5:
        return FLIPPED
    if flipped > PART_FLIPPED_FRACTION:
        return PART_FLIPPED
    if abs(speed) < STILL_SPEED:
        return STILL
    if speed < 0:
        return BACKWARD
    level = (pitch + math.pi) % (2 * math.pi) - math.pi
    if level > TILT:
        return NOSE_DOWN
    if level < -TILT:
        return NOSE_UP
    return UPRIGHT


MAX_FLIP_PENALTY = 1_000.0
"""The largest ``flip_penalty`` a config may set (per step; a step's velocity reward is a few)."""


class HalfCheetahOptions(StrictModel):
    """HalfCheetah's ``task_options``: what the planners aim for (the environment, its reward
    and the learner's are HalfCheetah-v5's whatever they are)."""

    flip_penalty: Float = Field(0.0, ge=0, le=MAX_FLIP_PENALTY)
    """Subtracted from the planners' reward for each predicted step whose torso is more than
    π/2 from upright (on its back). 0: the environment's reward alone, the paper's reading; the
    planners then find running on the back (``data/cheetah-fig9-transfer``: every teacher
    episode), which the reward does not tell from running upright. A penalty of 10 (as large as
    pytorch_mppi's HalfCheetah example sets for a roll past π/2) outweighs the velocity reward
    of any step below 10 m/s (the fastest runs here make 7)."""


def flip_penalised_reward(penalty: float) -> BatchedReward:
    """:func:`halfcheetah_reward` less ``penalty`` for each next state on its back (the pitch,
    taken modulo 2π, more than π/2 from upright): [B, 18], [B, 6], [B, 18] -> [B]."""

    def reward(state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
        pitch = next_state[:, PITCH_INDEX]
        wrapped = (pitch + math.pi) % (2 * math.pi) - math.pi
        on_its_back = (wrapped.abs() > math.pi / 2).to(next_state.dtype)
        return halfcheetah_reward(state, action, next_state) - penalty * on_its_back

    return reward


def halfcheetah_task(options: HalfCheetahOptions | None = None) -> Task:
    """The paper's HalfCheetah task: 50,000 random samples pretrain the model, 100,000 planner
    samples are transferred. ``options``: what the planners aim for
    (:class:`HalfCheetahOptions`; None: the environment's reward)."""
    penalty = options.flip_penalty if options is not None else 0.0
    return Task(
        name="halfcheetah",
        env_id=ENV_ID,
        reward=halfcheetah_reward if penalty == 0 else flip_penalised_reward(penalty),
        pretrain_samples=50_000,
        transfer_samples=100_000,
        behaviour=halfcheetah_behaviour,
        episode_steps=1000,  # HalfCheetah-v5's TimeLimit, inside this id's wrapper
        behaviour_names=("forward_speed", "pitch", "flipped_fraction"),
        gait=halfcheetah_gait,
        gaits=GAITS,
    )
