# The two readings of Algorithm 1's re-planning on the Table I setting (issue: the paper's open
# choices): random shooting, the effective-action planner with one growing pool (the default,
# the prose's reading) and with fresh sets (line 14 read literally), 3 seeds each, 30 epochs of
# 512 real steps, model pretrained on 3000 random samples. 9 runs, about 17 minutes on 2 cores.
name: readings_replanning
description: Algorithm 1's re-planning read two ways, Table I setting, 3 seeds
base:
  teacher: {epochs: 30, steps_per_epoch: 512}
grids:
  - tasks: [pothole]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
  - tasks: [pothole]
    methods: [eff-planner]
    seeds: [0, 1, 2]
    set: {effective_action.replanning: fresh}
