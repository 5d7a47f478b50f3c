# Figure 9 at a multi-seed protocol, piece 3 of 3 (seed 2): HalfCheetah TRPO from scratch
# (initial std = the clone's, the default), MB-MF and MB-TRPO. The paper transfers 100,000 planner
# samples (196 epochs); a run cannot be split, and there one MB-MF run alone is about 1.5
# CPU-hours (fine-tuning on the growing data set dominates the late epochs), so each teacher runs
# 100 epochs of 512 steps after the paper's 50,000 random samples: 51,200 planner samples, all
# transferred (transfer.samples 100,000, capped at what the teacher collected). Every learner
# then runs 300,000 TRPO steps (the issue's minimum), 5 deterministic evaluation episodes every
# 20,000 steps; its training episodes (stochastic actions) are kept in the episodes table.
# About 45 minutes on an otherwise idle 2-core machine (README "The HalfCheetah half in
# pieces"); the three pieces share one experiment name: one study, resumable with --resume.
name: fig9_multiseed_seed2
experiment: cheetah-fig9
description: HalfCheetah TRPO / MB-MF / MB-TRPO, seed 2 of 3 (Fig 9)
# learner.eval_timing in-rollout: the shipped runs' evaluation, from before the fix (README).
base:
  teacher: {epochs: 100, steps_per_epoch: 512}
  transfer: {samples: 100000}
  learner: {timesteps: 300000, eval_every: 20000, eval_episodes: 5, eval_timing: in-rollout}
grids:
  - tasks: [halfcheetah]
    methods: [mbmf, mbtrpo, trpo]
    seeds: [2]
