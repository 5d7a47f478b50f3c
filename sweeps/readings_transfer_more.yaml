# The paper's open choices, one at a time around the defaults, on the Pothole transfer at the
# reduced Figure 8 budget of README "Transfer comparison on Pothole": TRPO from scratch (with
# the clone's initial std, the default) and MB-TRPO, 3 seeds; teachers run 20 epochs of 512
# steps and transfer 10,000 samples; TRPO trains 100,352 steps with one evaluation episode per
# protocol (deterministic and stochastic) every 10,000 steps.
# This file: the reward (progress | timed) and the layout (default | offset | wall); the
# defaults, re-planning and pothole contact are in readings_transfer.yaml. 18 runs, about
# 40 minutes on 2 cores:
#   mbtrpo sweep sweeps/readings_transfer_more.yaml --out data/readings --resume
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
    set: {task_options.reward: timed}
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2]
    set: {task_options.layout: offset}
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2]
    set: {task_options.layout: wall}
