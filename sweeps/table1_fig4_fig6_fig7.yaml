# Table I and Figures 4, 6, 7: the Pothole planners (paper Section IV.A).
# 3 seeds x {random shooting, effective action, effective action without aggregation}, 30 epochs
# of 512 real steps, model pretrained on 3000 random samples; plus TRPO from scratch over the
# same real-sample budget for Figure 4's TRPO curve.
name: table1_fig4_fig6_fig7
description: Pothole planners, 3 seeds, with and without aggregation (Table I, Figs 4, 6, 7)
base:
  teacher: {epochs: 30, steps_per_epoch: 512}
grids:
  - tasks: [pothole]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
  - tasks: [pothole]
    methods: [eff-planner]
    seeds: [0, 1, 2]
    set: {teacher.aggregation: false}
  - tasks: [pothole]
    methods: [trpo]
    seeds: [0, 1, 2]
    set: {learner.timesteps: 18360, learner.n_steps: 512}  # 3000 + 30 x 512 real samples
