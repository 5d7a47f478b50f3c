# Figure 9: HalfCheetah learners (paper Section IV.B): 100,000 planner samples transferred.
# The teacher runs 196 epochs of 512 steps (100,352 planner steps) after 50,000 random samples.
# Hours per run on one CPU: meant for a cluster.
name: fig9
description: HalfCheetah MB-TRPO vs MB-MF vs TRPO, 10 seeds (Fig 9)
base:
  teacher: {epochs: 196}
  transfer: {samples: 100000}
  learner: {timesteps: 1000000, eval_every: 20000, eval_episodes: 5}
grids:
  - tasks: [halfcheetah]
    methods: [trpo, mbmf, mbtrpo]
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
