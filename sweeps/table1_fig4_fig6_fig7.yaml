# Table I and Figures 4, 6, 7: the Pothole planners (paper Section IV.A), from
# table1_planners.yaml, plus TRPO from scratch over the same real-sample budget for Figure 4's
# TRPO curve.
name: table1_fig4_fig6_fig7
description: Pothole planners, 3 seeds, with and without aggregation (Table I, Figs 4, 6, 7)
include: [table1_planners.yaml]
grids:
  - tasks: [pothole]
    methods: [trpo]
    seeds: [0, 1, 2]
    # 3000 + 30 x 512 real samples; the earlier evaluation and its default
    # eval_every, as shipped (README)
    set:
      {learner.timesteps: 18360, learner.n_steps: 512, learner.eval_every: 10000,
       learner.eval_timing: in-rollout}
