# Figure 9 at the paper's ten agents, under the learner's evaluation after each update
# (learner.eval_timing after-update, the default since the fix): seeds 4 and 5 of 0-9. The same
# settings as fig9_multiseed_seed*.yaml otherwise: HalfCheetah TRPO from scratch (initial std =
# the clone's), MB-MF and MB-TRPO; each teacher runs 100 epochs of 512 steps after the paper's
# 50,000 random samples (51,200 planner samples, all transferred); every learner runs 300,000
# TRPO steps (301,056: whole rollouts), evaluated at step 0, after the update past each 20,480
# (ten rollouts of 2048) and after the last update, 5 episodes per protocol. Measured cost per
# seed on 2 cores (Figure 9's 3 seeds): MB-TRPO 2168 s, MB-MF 2742 s, TRPO 324 s: this file is
# about 10,500 CPU-seconds, about 1.5 hours on an otherwise idle 2-core machine. The five files
# share one experiment name: one study, resumable with --resume.
#   mbtrpo sweep sweeps/fig9_10seeds_seeds4-5.yaml --out data/cheetah-fig9-10 --resume
name: fig9_10seeds_seeds4-5
experiment: cheetah-fig9-10
description: HalfCheetah TRPO / MB-MF / MB-TRPO, seeds 4-5 of 10 (Fig 9, after-update evaluation)
base:
  teacher: {epochs: 100, steps_per_epoch: 512}
  transfer: {samples: 100000}
  learner: {timesteps: 300000, eval_every: 20480, eval_episodes: 5}
grids:
  - tasks: [halfcheetah]
    methods: [mbmf, mbtrpo, trpo]
    seeds: [4, 5]
