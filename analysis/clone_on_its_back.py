"""Does a HalfCheetah clone inherit its teacher's gait but not the flip into it?

    python analysis/clone_on_its_back.py STORE [--episodes 3] [--settle 60] [--teacher FILE]

The HalfCheetah teachers of ``data/cheetah-fig9-transfer`` run on their backs (their episodes
are more than 90% flipped), while every clone, played from the teacher's upright start, stands
still. Each transfer run with artefacts in STORE has its behaviour-cloned policy
(``cloned_policy.pt``: the mean action through its own observation statistics) and its final
TRPO policy played from two kinds of start, ``--episodes`` each (seeds 0, 1, ...):

- **upright**: the environment's seeded reset (where the teacher's episodes start);
- **on its back**: the same reset with the torso turned over (``rooty`` = π, lifted 0.4 m so no
  part starts inside the floor), then ``--settle`` steps of zero action to let it fall and come
  to rest on its back; the policy then plays a full 1,000-step episode from there;
- with ``--teacher FILE`` (a shared teacher's ``teacher.pt`` from a store's ``teachers/``
  folder, not shipped: it holds the teacher's 100,352 planner transitions): **the teacher's
  states**, the simulator set exactly to the state the teacher was in halfway through its last
  ``--episodes`` episodes (the observation is ``qpos[1:]`` and ``qvel``, and the x position
  changes nothing), and the policy plays 1,000 steps from there. Only for runs whose teacher
  the file is (the runs of the file's ``teacher_id``).

Per run and policy and start: the mean return, forward speed (m/s) and share of steps flipped
(HalfCheetah's behaviour measures), printed as a Markdown table, then a JSON line per row.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mbtrpo.core.inheritance import model_policy, play_episode
from mbtrpo.results.store import ResultStore
from mbtrpo.run.artifacts import load_run
from mbtrpo.run.teachers import shared_teacher_id
from mbtrpo.tasks.halfcheetah import halfcheetah_gait

ROOTY, ROOTZ = 2, 1
"""``qpos`` entries of the torso's pitch and height."""


def turned_over(env: Any, seed: int, settle: int) -> Any:
    """``env`` reset with ``seed``, the torso turned on its back and settled under zero action
    for ``settle`` steps; then reset again and set to that settled state, so that the episode
    played from it has its full 1,000 steps. Returns the observation to play from."""
    env.reset(seed=seed)
    inner = env.unwrapped
    qpos, qvel = inner.data.qpos.copy(), inner.data.qvel.copy()
    qpos[ROOTY] = math.pi
    qpos[ROOTZ] += 0.4
    inner.set_state(qpos, np.zeros_like(qvel))
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(settle):
        env.step(zero)
    settled_qpos, settled_qvel = inner.data.qpos.copy(), inner.data.qvel.copy()
    env.reset(seed=seed)  # the time limit counts from here
    inner.set_state(settled_qpos, settled_qvel)
    return np.append(np.concatenate([settled_qpos[1:], settled_qvel]), 0.0)


def _teacher_states(
    path: Path | None, episodes: int
) -> tuple[str | None, list[np.ndarray[Any, Any]]]:
    """The teacher file's id and the states halfway through its last ``episodes`` episodes."""
    if path is None:
        return None, []
    saved = torch.load(path, weights_only=True, map_location="cpu")
    states = saved["state"]["planner_data"]["states"].double().numpy()
    ends = np.flatnonzero(np.asarray(saved["state"]["ends"], dtype=bool))
    starts = np.concatenate([[0], ends[:-1] + 1])
    middles = ((starts + ends) // 2)[-episodes:]
    if len(middles) < episodes:
        raise SystemExit(f"{path}: the teacher finished {len(middles)} episodes, not {episodes}")
    return str(saved["teacher_id"]), [states[i] for i in middles]


def restored(env: Any, seed: int, state: np.ndarray[Any, Any]) -> Any:
    """``env`` reset with ``seed`` and then set exactly to the teacher's observed ``state``
    (``qpos[1:]``, ``qvel``, the appended x velocity); returns that observation."""
    env.reset(seed=seed)
    inner = env.unwrapped
    qpos = np.concatenate([[0.0], state[:8]])
    inner.set_state(qpos, state[8:17])
    return state.copy()


def clone_policy(run: Any) -> Any:
    """The behaviour-cloned policy's mean action on raw observations, clipped to [-1, 1]."""
    policy, statistics = run.cloned_policy, run.cloned_statistics

    def act(observation: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        with torch.inference_mode():
            state = torch.as_tensor(observation, dtype=torch.float32)[None]
            mean = policy(statistics.normalise(state))[0]
        return np.clip(mean.numpy(), -1.0, 1.0)

    return act


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("store", type=Path)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--settle", type=int, default=60)
    parser.add_argument("--teacher", type=Path, default=None)
    args = parser.parse_args(argv)
    teacher_id, teacher_states = _teacher_states(args.teacher, args.episodes)
    torch.set_num_threads(1)
    runs = ResultStore(args.store).read("runs")
    runs = runs[(runs["status"] == "ok") & runs["artifacts"].notna()]
    rows = []
    for run_id in sorted(runs["run_id"]):
        run = load_run(args.store, str(run_id))
        if run.cloned_policy is None or run.task.name != "halfcheetah":
            continue
        assert run.policy is not None
        policies = {"clone": clone_policy(run), "final": model_policy(run.policy, True)}
        starts = ["upright", "on its back"]
        if teacher_id is not None and shared_teacher_id(run.config) == teacher_id:
            starts.append("teacher's states")
        for name, act in policies.items():
            for start in starts:
                env = run.task.make_env()
                played = []
                for seed in range(args.episodes):
                    if start == "upright":
                        observation, _ = env.reset(seed=seed)
                    elif start == "on its back":
                        observation = turned_over(env, seed, args.settle)
                    else:
                        observation = restored(env, seed, teacher_states[seed])
                    played.append(play_episode(act, env, observation, run.task))
                env.close()
                behaviours = [p.behaviour or {} for p in played]
                rows.append(
                    {
                        "run_id": str(run_id),
                        "variant": _variant(run.config),
                        "seed": run.config.seed,
                        "policy": name,
                        "start": start,
                        "return": float(np.mean([p.episode_return for p in played])),
                        "forward_speed": float(np.mean([b["forward_speed"] for b in behaviours])),
                        "flipped_fraction": float(
                            np.mean([b["flipped_fraction"] for b in behaviours])
                        ),
                        "gaits": [halfcheetah_gait(b) for b in behaviours],
                    }
                )
    if not rows:
        print(f"{args.store}: no HalfCheetah transfer run with artefacts", file=sys.stderr)
        return 2
    print(
        "| run | variant | seed | policy | start | return | forward speed (m/s) | flipped | gaits |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(
            f"| {row['run_id'][:8]} | {row['variant']} | {row['seed']} | {row['policy']} | "
            f"{row['start']} | {row['return']:.1f} | {row['forward_speed']:.2f} | "
            f"{row['flipped_fraction']:.2f} | {', '.join(str(g) for g in row['gaits'])} |"
        )
    for row in rows:
        print(json.dumps(row))
    return 0


def _variant(config: Any) -> str:
    from mbtrpo.report.variants import Variant

    return Variant.of(config).label


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
