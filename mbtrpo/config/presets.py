"""Named sets of explicit learner and transfer values (``learner.preset``,
``transfer.preset``), expanded before validation.

A preset is shorthand, not a setting: ``learner: {preset: zoo-halfcheetah}`` fills in the learner
keys below that the configuration does not set itself (a key given anywhere, in the file, by a
flag, by ``--set`` or by a sweep grid, wins over the preset), and the key ``preset`` is then
dropped. The stored configuration shows every value explicitly and the run id is that of the
same values written out by hand: a preset never enters a run id, and a preset changed later
cannot change what a stored run means.
"""

from __future__ import annotations

import copy
from typing import Any

ZOO_HALFCHEETAH: dict[str, Any] = {
    "timesteps": 1_000_000,
    "n_envs": 2,
    "n_steps": 1024,
    "batch_size": 128,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "learning_rate": 1e-3,
    "target_kl": 0.04,
    "n_critic_updates": 20,
    "cg_max_steps": 25,
    "cg_damping": 0.1,
    "net_arch": [64, 64],
    "log_std_init": 0.0,
    "normalize_observations": True,
    "normalize_rewards": True,
}
"""rl-baselines3-zoo's tuned TRPO hyperparameters for HalfCheetah (``hyperparams/trpo.yml``,
entry ``HalfCheetah-v3`` at commit eb5d9c7770abe9a60f5511193ebcb260dfdc2706, the same values as
``HalfCheetah-v4`` at commit 13a3fe74510342bc368b09d459d8117e470ab620): the ``&mujoco-defaults``
anchor (itself ``&pybullet-defaults`` with ``n_timesteps: 1e6``) plus ``target_kl: 0.04``.

- ``n_envs: 2``, ``n_steps: 1024``, ``batch_size: 128``, ``gamma: 0.99``, ``gae_lambda: 0.95``,
  ``cg_max_steps: 25``, ``cg_damping: 0.1``, ``n_critic_updates: 20``, ``learning_rate: 1e-3``,
  ``target_kl: 0.04``, ``n_timesteps: 1e6``: as written there.
- ``normalize: true``: the zoo wraps the training environments in ``VecNormalize`` with its
  defaults, i.e. observations *and* rewards normalised (``rl_zoo3/exp_manager.py``
  ``_maybe_normalize``; the discount of the reward normaliser is the algorithm's ``gamma``).
- ``policy: MlpPolicy`` without ``policy_kwargs``: sb3's defaults, a 64×64 tanh MLP for the
  policy and the value function with orthogonal initialisation and ``log_std_init: 0``.
- ``sub_sampling_factor: 1``: sb3-contrib's default, which the learner always uses.

Its published result (``benchmark.md``: one run of 1M steps, then 150 deterministic episodes)
is 1785.476 ± 68.672 on HalfCheetah-v3; this project runs HalfCheetah-v5.
"""

LEARNER_PRESETS: dict[str, dict[str, Any]] = {"zoo-halfcheetah": ZOO_HALFCHEETAH}
"""Preset name -> explicit learner values."""

NAGABANDI_HALFCHEETAH: dict[str, Any] = {
    "epochs": 300,
    "batch_size": 512,
    "learning_rate": 1e-3,
    "weight_decay": 1e-3,
    "dagger_iterations": 3,
    "dagger_rollouts": 2,
    "log_std": -0.6931471805599453,
}
"""Nagabandi et al. (2017)'s MB-MF imitation on HalfCheetah, as their published ``mbmf.py``
(anagabandi/nn_dynamics) runs it: 300 epochs of behaviour cloning (batch 512, Adam 1e-3, an L2
penalty of 1e-3 on the weights, here Adam's ``weight_decay``), then 3 DAgger iterations of 2
on-policy rollouts each labelled by the MPC, then TRPO from an initial std of 0.5 (log 0.5).
Their policy is this project's 64×64 tanh MLP (``learner.net_arch``'s default). Their loss is
the mean squared error, ours ½‖a − μ‖²: the same minimiser, a constant factor on the gradient
that Adam's step normalises away."""

NAGABANDI_POTHOLE: dict[str, Any] = dict(NAGABANDI_HALFCHEETAH)
"""The same imitation on Pothole (its episodes are at most 400 steps: a DAgger iteration is
two of them)."""

TRANSFER_PRESETS: dict[str, dict[str, Any]] = {
    "nagabandi-halfcheetah": NAGABANDI_HALFCHEETAH,
    "nagabandi-pothole": NAGABANDI_POTHOLE,
}
"""Preset name -> explicit transfer values (``transfer.preset``)."""

_PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "learner": LEARNER_PRESETS,
    "transfer": TRANSFER_PRESETS,
}


def expand_presets(values: dict[str, Any]) -> None:
    """Replace ``values[section]["preset"]`` (learner, transfer) by the preset's values that
    ``values`` leaves unset, in place. Raises :class:`ValueError` (one line) for an unknown or
    non-text name."""
    for section, presets in _PRESETS.items():
        inner = values.get(section)
        if not isinstance(inner, dict) or "preset" not in inner:
            continue
        name = inner.pop("preset")
        if not isinstance(name, str) or name not in presets:
            known = ", ".join(sorted(presets))
            raise ValueError(f"{section}.preset: unknown preset {name!r}; known presets: {known}")
        for key, value in presets[name].items():
            inner.setdefault(key, copy.deepcopy(value))  # a preset is never shared or changed


def preset_of(learner: dict[str, Any]) -> str | None:
    """The preset whose values ``learner`` (a learner section, every value explicit) holds, the
    number of steps aside (a preset's runs may be shorter or longer), or None."""
    for name, preset in LEARNER_PRESETS.items():
        if all(
            _same(learner.get(key), value) for key, value in preset.items() if key != "timesteps"
        ):
            return name
    return None


def _same(held: Any, value: Any) -> bool:
    if isinstance(value, list):  # a tuple in a validated configuration
        return isinstance(held, (list, tuple)) and list(held) == value
    return bool(held == value)
