# The readings' learner claims at the paper's ten agents, under the learner's evaluation after
# each update (learner.eval_timing after-update, the default since the fix), piece 1 of 2:
# seeds 0-4. The Pothole transfer at the reduced Figure 8 budget of README "Transfer comparison
# on Pothole": TRPO from scratch (the clone's initial std, the default) and MB-TRPO; teachers run
# 20 epochs of 512 steps and transfer 10,000 samples; TRPO trains 100,352 steps, evaluated at
# step 0, after the update past each 10,240 and after the last update, 10 episodes per protocol.
# The readings one at a time around the defaults: re-planning (pool | fresh: MB-TRPO's teacher
# only), pothole contact, the reward, the layout. The combination timed + fresh is
# readings_combined_learners_*.yaml. 55 runs; mbtrpo sweep FILE --dry-run says the estimate.
# Into a store of their own, data/readings-10, so that a batch ships as soon as it is done
# without switching the README's readings table (data/readings, the earlier evaluation at
# 3 seeds) to fewer after-update seeds; the README cites data/readings-10 once it is whole.
#   mbtrpo sweep sweeps/readings_learners_10_a.yaml --out data/readings-10 --resume
#   mbtrpo sweep sweeps/readings_learners_10_b.yaml --out data/readings-10 --resume
name: readings
description: The readings' learner claims, Pothole transfer, seeds 0-4 of 10 (after-update)
base:
  teacher: {epochs: 20}
  learner: {timesteps: 100000, eval_every: 10240, eval_episodes: 10}
grids:
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2, 3, 4]
  - tasks: [pothole]
    methods: [mbtrpo]
    seeds: [0, 1, 2, 3, 4]
    set: {effective_action.replanning: fresh}
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2, 3, 4]
    set: {task_options.pothole_ends_episode: true}
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2, 3, 4]
    set: {task_options.reward: timed}
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2, 3, 4]
    set: {task_options.layout: offset}
  - tasks: [pothole]
    methods: [trpo, mbtrpo]
    seeds: [0, 1, 2, 3, 4]
    set: {task_options.layout: wall}
