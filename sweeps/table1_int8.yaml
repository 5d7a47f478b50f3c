# The 9 Pothole planner runs behind Table I and Figures 4, 6, 7 (3 seeds x {random shooting,
# effective action, effective action without aggregation}, 30 epochs of 512 real steps), with
# the planners' model in int8 (dynamics.planning_precision; training stays float32). About twice
# as fast as float32 on this machine's AVX-512 VNNI CPU; an approximation: BENCHMARKS.md
# compares its results with table1_fig4_fig6_fig7.yaml's float32 runs.
name: table1_int8
description: Pothole planners with int8 planning, 3 seeds, with and without aggregation
base:
  teacher: {epochs: 30, steps_per_epoch: 512}
  dynamics: {planning_precision: int8}
grids:
  - tasks: [pothole]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
  - tasks: [pothole]
    methods: [eff-planner]
    seeds: [0, 1, 2]
    set: {teacher.aggregation: false}
