"""Behaviour cloning, the weight transfer into TRPO, and the transfer metrics."""

import math

import numpy as np
import pandas as pd
import pytest
import torch

from mbtrpo.config.sections import LearnerConfig, TransferConfig
from mbtrpo.core.learner import build_trpo, discounted_returns, normalise_for, warm_start
from mbtrpo.core.transfer import clone_behaviour, half_squared_error
from mbtrpo.report.transfer_metrics import LearningCurve, transfer_metrics
from mbtrpo.tasks import make_task


def _teacher_like_data(count: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """States in the Pothole square, actions = a smooth 'teacher' (toward the goal) + noise."""
    generator = torch.Generator().manual_seed(seed)
    states = torch.rand(count, 2, generator=generator) * 50
    toward_goal = torch.tensor([45.0, 45.0]) - states
    teacher = (toward_goal / toward_goal.norm(dim=1, keepdim=True)).clamp(-1, 1)
    noise = 0.05 * torch.randn(count, 2, generator=generator)
    return states, (teacher + noise).clamp(-1, 1)


def test_bc_loss_falls_and_the_clone_matches_the_teacher_on_held_out_states() -> None:
    states, actions = _teacher_like_data(4000, seed=0)
    config = TransferConfig(epochs=40)
    cloned = clone_behaviour(states, actions, (64, 64), config, torch.Generator().manual_seed(1))
    losses = [epoch.train_loss for epoch in cloned.history]
    assert losses[-1] < 0.2 * losses[0]
    assert cloned.history[-1].validation_loss < 0.2 * cloned.history[0].validation_loss

    fresh_states, fresh_actions = _teacher_like_data(1000, seed=2)
    error = half_squared_error(
        cloned.policy, cloned.statistics.normalise(fresh_states), fresh_actions
    )
    # The noise alone costs ½·2·0.05² = 0.0025; a clone that ignored the state would cost ~0.5.
    assert error < 0.02
    assert torch.allclose(cloned.policy.log_std, torch.full((2,), config.log_std))


def test_same_seed_same_clone() -> None:
    states, actions = _teacher_like_data(500, seed=0)
    config = TransferConfig(epochs=3)
    first = clone_behaviour(states, actions, (16,), config, torch.Generator().manual_seed(3))
    second = clone_behaviour(states, actions, (16,), config, torch.Generator().manual_seed(3))
    for a, b in zip(first.policy.parameters(), second.policy.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("normalise", [True, False])
def test_before_any_update_trpo_acts_as_the_clone(normalise: bool) -> None:
    task = make_task("pothole")
    states, actions = _teacher_like_data(2000, seed=0)
    transfer = TransferConfig(epochs=5, log_std=-1.3)
    learner = LearnerConfig(net_arch=(32, 32), normalize_observations=normalise)
    cloned = clone_behaviour(
        states,
        actions,
        learner.net_arch,
        transfer,
        torch.Generator().manual_seed(0),
        normalise_states=normalise,
    )
    model = build_trpo(task, learner, seed=0, log_std_init=transfer.log_std)
    warm_start(model, cloned)
    probe, _ = _teacher_like_data(300, seed=9)
    trpo_input = torch.as_tensor(normalise_for(model, probe.numpy()), dtype=torch.float32)
    with torch.no_grad():
        distribution = model.policy.get_distribution(trpo_input)
        trpo_mean = distribution.distribution.mean
        clone_mean = cloned.policy(cloned.statistics.normalise(probe))
    torch.testing.assert_close(trpo_mean, clone_mean, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(model.policy.log_std.detach(), torch.full((2,), -1.3))
    deterministic, _ = model.predict(normalise_for(model, probe.numpy()), deterministic=True)
    np.testing.assert_allclose(deterministic, clone_mean.clamp(-1, 1).numpy(), atol=1e-5)


def test_fresh_statistics_keep_the_clones_weights_and_sb3s_normaliser() -> None:
    # transfer.observation_statistics: fresh: TRPO's actor is the clone's, its normaliser
    # starts as TRPO from scratch has it (mean 0, variance 1), not at the cloned states'.
    task = make_task("pothole")
    states, actions = _teacher_like_data(2000, seed=0)
    transfer = TransferConfig(epochs=5, observation_statistics="fresh")
    learner = LearnerConfig(net_arch=(32, 32))
    cloned = clone_behaviour(
        states, actions, learner.net_arch, transfer, torch.Generator().manual_seed(0)
    )
    fresh = build_trpo(task, learner, seed=0, log_std_init=transfer.log_std)
    warm_start(fresh, cloned, transfer.observation_statistics)
    teacher = build_trpo(task, learner, seed=0, log_std_init=transfer.log_std)
    warm_start(teacher, cloned)
    normaliser = fresh.get_env().obs_rms  # type: ignore[union-attr]
    np.testing.assert_array_equal(normaliser.mean, np.zeros(2))
    np.testing.assert_array_equal(normaliser.var, np.ones(2))
    np.testing.assert_allclose(teacher.get_env().obs_rms.mean, states.mean(0), rtol=1e-5)  # type: ignore[union-attr]
    # The same networks (the actor the clone's, the critic seed 0's): only the normaliser moved.
    for a, b in zip(fresh.policy.parameters(), teacher.policy.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_discounted_returns_restart_at_episode_ends() -> None:
    rewards = torch.tensor([1.0, 1.0, 1.0, 2.0, 2.0])
    ends = torch.tensor([False, False, True, False, False])
    returns = discounted_returns(rewards, ends, gamma=0.5)
    torch.testing.assert_close(returns, torch.tensor([1.75, 1.5, 1.0, 3.0, 2.0]))


def _curves(run_id: str, real_offset: int, returns: list[float]) -> pd.DataFrame:
    learner = [0, 1000, 2000, 3000, 4000][: len(returns)]
    return pd.DataFrame(
        {
            "run_id": run_id,
            "stage": "learner",
            "learner_samples": learner,
            "real_samples": [real_offset + x for x in learner],
            "eval_return_mean": returns,
        }
    )


def test_transfer_metrics_on_hand_made_curves() -> None:
    curves = pd.concat(
        [
            _curves("target", 500, [10.0, 20.0, 30.0, 40.0, 40.0]),
            _curves("baseline", 0, [0.0, 10.0, 20.0, 20.0, 30.0]),
            pd.DataFrame(
                {
                    "run_id": ["target"],
                    "stage": ["teacher"],
                    "learner_samples": [None],
                    "real_samples": [500],
                    "eval_return_mean": [None],
                }
            ),
        ]
    )
    target = LearningCurve.from_curves(curves, "target")
    baseline = LearningCurve.from_curves(curves, "baseline")
    metrics = transfer_metrics(target, baseline, threshold=25.0, final_points=2)
    assert metrics.jumpstart == 10.0
    assert metrics.asymptotic_target == 40.0 and metrics.asymptotic_baseline == 25.0
    assert metrics.asymptotic_gain == 15.0
    # Trapezoids of width 1000: target 15+25+35+40 = 115 -> 115,000; baseline 5+15+20+25 = 65.
    assert metrics.area_target == 115_000 and metrics.area_baseline == 65_000
    assert metrics.total_reward_gain == 50_000
    assert metrics.transfer_ratio == pytest.approx(50 / 65)
    # Target reaches 25 at learner step 2000 = real step 2500; baseline at 4000.
    assert metrics.time_to_threshold_target == 2500
    assert metrics.time_to_threshold_target_learner == 2000
    assert metrics.time_to_threshold_baseline == 4000
    # The return at a real-sample count: the last evaluation at or before it.
    assert target.return_at(2499) == 20.0 and target.return_at(2500) == 30.0
    assert math.isnan(target.return_at(499))  # before the target's first evaluation
    never = transfer_metrics(target, baseline, threshold=99.0)
    assert math.isnan(never.time_to_threshold_target)
    with pytest.raises(ValueError, match="no learner curve"):
        LearningCurve.from_curves(curves, "missing")


def test_fresh_statistics_are_a_new_run_on_the_same_shared_teacher() -> None:
    from mbtrpo.config.building import build_config
    from mbtrpo.run.teachers import shared_teacher_id

    plain = build_config({"method": "mbtrpo"})
    teacher = build_config({"method": "mbtrpo", "transfer": {"observation_statistics": "teacher"}})
    fresh = build_config({"method": "mbtrpo", "transfer": {"observation_statistics": "fresh"}})
    assert plain.run_id() == teacher.run_id() != fresh.run_id()
    assert shared_teacher_id(plain) == shared_teacher_id(fresh) is not None


def test_fresh_statistics_without_a_normaliser_are_refused() -> None:
    from mbtrpo.config.building import build_config
    from mbtrpo.config.sections import ConfigError

    values = {
        "method": "mbtrpo",
        "transfer": {"observation_statistics": "fresh"},
        "learner": {"normalize_observations": False},
    }
    with pytest.raises(ConfigError, match=r"needs learner\.normalize_observations true"):
        build_config(values)
