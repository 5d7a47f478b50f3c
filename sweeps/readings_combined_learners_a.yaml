# The readings combined where the paper's Table I points (the timed reward with fresh
# re-planning), on the readings' learner claims: MB-TRPO's teacher under both switches at the
# reduced Figure 8 budget (as readings_learners_10_*.yaml, whose TRPO runs under the timed reward
# are this reading's baseline: TRPO has no re-planning), under the evaluation after each update,
# piece 1 of 2: seeds 0-4. Costly: the timed reward makes Equation 5 stricter and every fresh
# re-plan draws a new set of K + i·v sequences, so the teacher re-plans far more than either
# switch alone (measured on the Table I planner under load: about 4 minutes per 512-step epoch
# on one core, against under 1 for the pool). mbtrpo sweep FILE --dry-run says the estimate.
# Into a store of their own, data/readings-10, so that a batch ships as soon as it is done
# without switching the README's readings table (data/readings, the earlier evaluation at
# 3 seeds) to fewer after-update seeds; the README cites data/readings-10 once it is whole.
#   mbtrpo sweep sweeps/readings_combined_learners_a.yaml --out data/readings-10 --resume
#   mbtrpo sweep sweeps/readings_combined_learners_b.yaml --out data/readings-10 --resume
name: readings
description: MB-TRPO under the timed reward with fresh re-planning, seeds 0-4 of 10
base:
  teacher: {epochs: 20}
  learner: {timesteps: 100000, eval_every: 10240, eval_episodes: 10}
grids:
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2, 3, 4]
    set: {task_options.reward: timed, effective_action.replanning: fresh}
