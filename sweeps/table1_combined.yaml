# The readings combined where the paper's Table I points: the timed reward (a per-step cost) with
# fresh re-planning (Algorithm 1 line 14 read literally), on the Table I planners: 3 seeds x 30
# epochs of 512 steps, the model pretrained on 3000 random samples. Random shooting has no
# re-planning, so its runs are the timed-reward reading's (readings_planners.yaml, the same run
# ids, already in data/readings); --resume runs the 3 effective-action runs. Costly: under the
# timed reward the first action is rarely effective, and each fresh re-plan i evaluates a new set
# of K + i·v sequences (up to 7,750 per state against the pool's 400): about 4 minutes per
# 512-step epoch on one core (measured under load), so about 2 hours per run, 6 CPU-hours in all
# (until one such run is in the store the dry run takes the rate of other teacher settings and
# says it may be far off: it shows minutes). Checkpointed after every
# epoch: an interrupted run continues with --resume while its store survives.
#   mbtrpo sweep sweeps/table1_combined.yaml --out data/readings --resume
name: readings
description: Table I planners under the timed reward with fresh re-planning, 3 seeds
base:
  teacher: {epochs: 30, steps_per_epoch: 512}
grids:
  - tasks: [pothole]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
    set: {task_options.reward: timed, effective_action.replanning: fresh}
