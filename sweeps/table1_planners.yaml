# The 9 Pothole planner runs behind Table I and Figures 4, 6, 7 (paper Section IV.A):
# 3 seeds x {random shooting, effective action, effective action without aggregation}, 30 epochs
# of 512 real steps, model pretrained on 3000 random samples. table1_fig4_fig6_fig7.yaml includes
# this file (same experiment name, so the same run ids) and adds TRPO for Figure 4.
name: table1_planners
experiment: table1_fig4_fig6_fig7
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
