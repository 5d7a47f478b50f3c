# The mode-averaging experiment on Pothole, paired on the teachers of data/fig8-transfer (the
# Figure 8 budget: 20 teacher epochs, the 10,000 most recent planner transitions): a teacher
# passes the largest pothole on both sides, and a clone of all its transitions averages the
# two detours. Here MB-TRPO's clone learns from one side only: the transitions of the
# teacher's finished episodes that pass it on the left (large_pothole_side +1), or on the
# right (-1). Only the clone is measured (learner.timesteps 0: its episodes from the teacher's
# starts, pothole steps, goal reached); the all-data arm is the BC runs of
# fig8_transfer_seeds*.yaml (the same teacher, the same clone). Run into the same store, so that
# each run takes its seed's shared teacher (mbtrpo sweep FILE --dry-run says which).
#   mbtrpo sweep sweeps/fig8_mode_averaging.yaml --out data/fig8-transfer --resume
name: fig8_mode_averaging
experiment: fig8-transfer
description: Pothole MB-TRPO cloned from one side of the largest pothole only (mode averaging), 10 seeds
base:
  teacher: {epochs: 20}
  transfer: {samples: 10000}
  learner: {timesteps: 0, eval_every: 10240, eval_episodes: 10}
grids:
  - tasks: [pothole]
    methods: [mbtrpo]
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    set: {transfer.behaviour_filter: {large_pothole_side: 1}}
  - tasks: [pothole]
    methods: [mbtrpo]
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    set: {transfer.behaviour_filter: {large_pothole_side: -1}}
