# The paper's open choices, one at a time around the defaults, on the Table I setting (issue:
# the paper's open choices as switches): random shooting and the effective-action planner,
# 3 seeds, 30 epochs of 512 real steps, the model pretrained on 3000 random samples.
# The readings: Algorithm 1's re-planning (pool | fresh: readings_replanning.yaml, included),
# the reward (progress | timed), pothole contact (every step inside costs -100 | entering ends
# the episode) and the layout (default | offset | wall). 33 runs; the 9 of the re-planning
# sweep are in data/readings already, so `--resume` runs 24, about 55 minutes on 2 cores.
#   mbtrpo sweep sweeps/readings_planners.yaml --out data/readings --resume
name: readings
description: The paper's open choices one at a time, Table I planners, 3 seeds
include: [readings_replanning.yaml]
base:
  teacher: {epochs: 30, steps_per_epoch: 512}
grids:
  - tasks: [pothole]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
    set: {task_options.reward: timed}
  - tasks: [pothole]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
    set: {task_options.pothole_ends_episode: true}
  - tasks: [pothole]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
    set: {task_options.layout: offset}
  - tasks: [pothole]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
    set: {task_options.layout: wall}
