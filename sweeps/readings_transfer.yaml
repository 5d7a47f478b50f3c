# The paper's open choices, one at a time around the defaults, on the Pothole transfer at the
# reduced Figure 8 budget of README "Transfer comparison on Pothole": TRPO from scratch (with
# the clone's initial std, the default) and MB-TRPO, 3 seeds; teachers run 20 epochs of 512
# steps and transfer 10,000 samples; TRPO trains 100,352 steps with one evaluation episode per
# protocol (deterministic and stochastic) every 10,000 steps.
# This file: the defaults, re-planning (pool | fresh: MB-TRPO's teacher only) and pothole
# contact (per step | ends the episode); readings_transfer_more.yaml: the reward and the
# layouts. 15 runs (TRPO has no re-planning: its fresh-set runs are the default's), about
# 35 minutes on 2 cores:
#   mbtrpo sweep sweeps/readings_transfer.yaml --out data/readings --resume
name: readings
description: The paper's open choices one at a time, Pothole transfer (fig8-small), 3 seeds
# learner.eval_timing in-rollout: the shipped runs' evaluation, from before the fix (README).
base:
  teacher: {epochs: 20}
  learner: {timesteps: 100000, eval_every: 10000, eval_episodes: 1, eval_timing: in-rollout}
grids:
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2]
  - tasks: [pothole]
    methods: [mbtrpo]
    seeds: [0, 1, 2]
    set: {effective_action.replanning: fresh}
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2]
    set: {task_options.pothole_ends_episode: true}
