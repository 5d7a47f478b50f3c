# Figure 8: Pothole learners (paper Section IV.B): 10,000 planner samples transferred.
# The teacher runs 20 epochs (10,240 planner steps) so that 10,000 transitions exist.
name: fig8
description: Pothole MB-TRPO vs MB-MF vs TRPO, 10 seeds (Fig 8)
base:
  teacher: {epochs: 20}
  transfer: {samples: 10000}
  learner: {timesteps: 500000, eval_every: 10000, eval_episodes: 1}  # deterministic, fixed start
grids:
  - tasks: [pothole]
    methods: [trpo, mbmf, mbtrpo]
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
