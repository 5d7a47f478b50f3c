# Figure 8 at the paper's ten agents, under the learner's evaluation after each update
# (learner.eval_timing after-update, the default since the fix), piece 1 of 2: seeds 0-4.
# The reduced budget of README "Transfer comparison on Pothole": teachers run 20 epochs
# (3000 random + 10,240 planner samples) and transfer 10,000 samples; TRPO trains 100,352 steps,
# evaluated at step 0, after the update that passes each 10,240 (five rollouts of 2048) and after
# the last update, 10 episodes per protocol (the deterministic ones repeat one episode, Pothole's
# start being fixed; the stochastic ones are 10 draws of the policy's noise). 5 seeds x {TRPO from
# scratch with the clone's initial std (log std -1, the default) and with sb3's (log std 0),
# MB-MF and MB-TRPO with critic pre-training, MB-TRPO without it (the default)}: 25 runs, about
# 45 minutes on 2 cores (mbtrpo sweep FILE --dry-run).
#   mbtrpo sweep sweeps/fig8_10seeds_a.yaml --out data/fig8-10 --resume
#   mbtrpo sweep sweeps/fig8_10seeds_b.yaml --out data/fig8-10 --resume
name: fig8_10seeds_a
experiment: fig8-10
description: Pothole MB-TRPO vs MB-MF vs TRPO at the reduced budget, seeds 0-4 of 10 (Fig 8)
base:
  teacher: {epochs: 20}
  transfer: {samples: 10000}
  learner: {timesteps: 100000, eval_every: 10240, eval_episodes: 10}
grids:
  - tasks: [pothole]
    methods: [mbtrpo, trpo]
    seeds: [0, 1, 2, 3, 4]
  - tasks: [pothole]
    methods: [mbmf, mbtrpo]
    seeds: [0, 1, 2, 3, 4]
    set: {learner.critic_pretraining: true}
  - tasks: [pothole]
    methods: [trpo]
    seeds: [0, 1, 2, 3, 4]
    set: {learner.log_std_init: 0.0}
