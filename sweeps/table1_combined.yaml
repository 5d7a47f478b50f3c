# The readings combined where the paper's Table I points: the timed reward (a per-step cost) with
# fresh re-planning (Algorithm 1 line 14 read literally), on the Table I planners: 3 seeds x 30
# epochs of 512 steps, the model pretrained on 3000 random samples. Random shooting has no
# re-planning, so its runs are the timed-reward reading's (readings_planners.yaml, the same run
# ids, already in data/readings); --resume runs the 3 effective-action runs. Measured: each
# effective-action run took 1455-1515 CPU-seconds (wall 2195-2261 s on one core beside other work):
# under the timed reward the first action is rarely effective, and each fresh re-plan i evaluates
# a new set of K + i·v sequences (up to 7,750 per state against the pool's 400). Checkpointed
# after every epoch: an interrupted run continues with --resume while its store survives (and the
# code version is the one that wrote the checkpoint). All 6 runs are in data/readings.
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
