# What the clone inherits on Pothole at the Figure 8 budget (the reduced budget of README
# "Transfer comparison on Pothole", the settings of data/fig8-10): teachers run 20 epochs
# (3000 random + 10,240 planner samples) and transfer 10,000 samples; TRPO trains 100,352 steps,
# evaluated at step 0, after the update that passes each 10,240 and after the last update,
# 10 episodes per protocol. Every transfer run measures its clone (retention, explained variance,
# behaviour: docs/methods.md).
# Four transfer variants on each of the two teachers (MB-TRPO's effective-action planner and
# MB-MF's random shooting), each teacher made once and shared by its four variants:
#   the paper's BC | DAgger as Nagabandi et al. (transfer.preset nagabandi-pothole)
#   | denoised labels (top-k) | denoised labels + DAgger; and TRPO from scratch.
# Piece 4 of 5 (seeds 6-7): 18 runs, 4 teachers.
#   mbtrpo sweep sweeps/fig8_transfer_seeds6-7.yaml --out data/fig8-transfer --resume
name: fig8_transfer_seeds6-7
experiment: fig8-transfer
description: Pothole transfer variants (BC, DAgger, denoised labels, both) on shared teachers, seeds 6-7 of 10
base:
  teacher: {epochs: 20}
  transfer: {samples: 10000}
  learner: {timesteps: 100000, eval_every: 10240, eval_episodes: 10}
grids:
  - tasks: [pothole]
    methods: [mbtrpo, mbmf, trpo]
    seeds: [6, 7]
  - tasks: [pothole]
    methods: [mbtrpo, mbmf]
    seeds: [6, 7]
    set: {transfer.preset: nagabandi-pothole}
  - tasks: [pothole]
    methods: [mbtrpo, mbmf]
    seeds: [6, 7]
    set: {transfer.labels: top-k}
  - tasks: [pothole]
    methods: [mbtrpo, mbmf]
    seeds: [6, 7]
    set: {transfer.preset: nagabandi-pothole, transfer.labels: top-k}
