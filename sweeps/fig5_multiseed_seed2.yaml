# Figure 5 at a multi-seed protocol, piece 3 of 3 (seed 2): the HalfCheetah planners and
# TRPO over the same real samples. The model is pretrained on the paper's 50,000 random samples;
# each planner runs 20 epochs of 512 real steps. Why 20: a run cannot be split, and the fresh-set
# reading of Algorithm 1 (effective_action.replanning: fresh) re-plans about 8 times per step on
# HalfCheetah, each re-plan a new set of K + i·v sequences through H model calls, about 0.3 s
# per step here (BENCHMARKS.md): 20 epochs keep that run under about 50 CPU-minutes, so that the
# piece ends within the hour on 2 cores; random shooting and the pool reading take about 12 and 10
# minutes at this budget. TRPO from scratch gets the same 60,240 real samples (50,000 + 20 x 512,
# in rollouts of 512). The three pieces share one experiment name: one study, resumable with
# --resume.
name: fig5_multiseed_seed2
experiment: cheetah-fig5
description: HalfCheetah planners (both re-planning readings) and TRPO, seed 2 of 3 (Fig 5)
base:
  teacher: {epochs: 20, steps_per_epoch: 512}
grids:
  - tasks: [halfcheetah]
    methods: [rs-planner, eff-planner]
    seeds: [2]
  - tasks: [halfcheetah]
    methods: [eff-planner]
    seeds: [2]
    set: {effective_action.replanning: fresh}
  - tasks: [halfcheetah]
    methods: [trpo]
    seeds: [2]
    set: {learner.timesteps: 60240, learner.n_steps: 512}
