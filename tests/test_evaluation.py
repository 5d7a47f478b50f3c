"""The learner's evaluation under both protocols: deterministic and stochastic episodes."""

from pathlib import Path

import numpy as np
import pandas as pd
import torch

from mbtrpo.artifacts import load_run
from mbtrpo.cli import main
from mbtrpo.config import LearnerConfig
from mbtrpo.learner import build_trpo, evaluate
from mbtrpo.tasks import make_task
from mbtrpo.transfer_metrics import LearningCurve
from tests.conftest import TINY_CLI_FLAGS


def test_stochastic_episodes_are_reproducible_and_leave_torch_s_stream_alone() -> None:
    task = make_task("pothole")
    model = build_trpo(task, LearnerConfig(n_steps=64, net_arch=(8,)), seed=0, log_std_init=0.0)
    env = task.make_env()
    torch.manual_seed(123)
    before = torch.get_rng_state()
    first = evaluate(model, env, 2, seed=7, deterministic=False)
    assert torch.equal(torch.get_rng_state(), before)  # training draws what it would have
    again = evaluate(model, env, 2, seed=7, deterministic=False)
    other = evaluate(model, env, 2, seed=8, deterministic=False)
    mean_action = evaluate(model, env, 2, seed=7)
    assert first == again and first != other
    assert first[0] != first[1]  # each episode draws its own actions
    assert mean_action[0] == mean_action[1] and mean_action[0] not in first  # fixed start


def _trpo(out: Path, eval_every: int) -> None:
    flags = ["--set", f"learner.eval_every={eval_every}", "--set", "learner.log_std_init=0.0"]
    args = ["run", "--method", "trpo", "--out", str(out), "--quiet", *TINY_CLI_FLAGS, *flags]
    assert main(args) == 0


def test_both_protocols_are_recorded_and_training_is_as_without_evaluation(
    tmp_path: Path,
) -> None:
    _trpo(tmp_path / "evaluated", 256)
    _trpo(tmp_path / "unevaluated", 0)
    curves = pd.read_parquet(tmp_path / "evaluated/curves")
    learner = curves[curves["stage"] == "learner"]
    assert len(learner) == 3  # at 0, 256 and 512 learner steps
    assert learner["eval_stochastic_return_mean"].notna().all()
    assert learner["eval_stochastic_return_std"].notna().all()  # 2 episodes each
    assert not np.allclose(learner["eval_stochastic_return_mean"], learner["eval_return_mean"])
    # Evaluating, with either protocol, changes nothing in training: same episodes, same
    # final policy, parameter for parameter.
    trained = pd.read_parquet(tmp_path / "evaluated/episodes")
    alone = pd.read_parquet(tmp_path / "unevaluated/episodes")
    assert len(trained) >= 1
    np.testing.assert_array_equal(trained["episode_return"], alone["episode_return"])
    run_id = str(learner["run_id"].iloc[0])
    other_id = str(pd.read_parquet(tmp_path / "unevaluated/runs")["run_id"].iloc[0])
    policies = [
        load_run(tmp_path / "evaluated", run_id).policy,
        load_run(tmp_path / "unevaluated", other_id).policy,
    ]
    assert policies[0] is not None and policies[1] is not None
    first, second = (p.policy.state_dict() for p in policies)
    assert all(torch.equal(first[key], second[key]) for key in first)
    drawn = LearningCurve.from_curves(curves, run_id, "stochastic")
    np.testing.assert_array_equal(drawn.returns, learner["eval_stochastic_return_mean"])
