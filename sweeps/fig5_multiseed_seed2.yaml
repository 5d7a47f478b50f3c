# Figure 5 at a multi-seed protocol, piece 3 of 3 (seed 2): the HalfCheetah planners and
# TRPO over the same real samples. The model is pretrained on the paper's 50,000 random samples;
# each planner runs 30 epochs of 512 real steps (the paper's Pothole figures' 30). Why 30: a run
# cannot be split, and the fresh-set reading of Algorithm 1 (effective_action.replanning: fresh)
# re-plans about 8 times per step on HalfCheetah, each re-plan a new set of K + i·v sequences
# through H model calls: 136 ms per step against random shooting's 25 (BENCHMARKS.md), so that
# run is about 40 CPU-minutes at 30 epochs and would pass the hour near 45; random shooting and
# the pool reading take about 11 minutes each. The piece's estimate is then about 40 minutes on
# an otherwise idle 2-core machine (README "The HalfCheetah half in pieces"). TRPO from scratch
# gets the same 65,360 real samples (50,000 + 30 x 512, in rollouts of 512). The experiment name
# is fig5's, so that the runs of sweeps/fig5.yaml are these (the same run ids) and the three
# pieces are one study; resumable with --resume.
name: fig5_multiseed_seed2
experiment: fig5
description: HalfCheetah planners (both re-planning readings) and TRPO, seed 2 of 3 (Fig 5)
# learner.eval_timing in-rollout: the shipped runs' evaluation, from before the fix (README).
base:
  teacher: {epochs: 30, steps_per_epoch: 512}
grids:  # the long fresh-set run first, so that the three short runs share the other core
  - tasks: [halfcheetah]
    methods: [eff-planner]
    seeds: [2]
    set: {effective_action.replanning: fresh}
  - tasks: [halfcheetah]
    methods: [rs-planner, eff-planner]
    seeds: [2]
  - tasks: [halfcheetah]
    methods: [trpo]
    seeds: [2]
    # 50,000 + 30 x 512 real samples; the earlier evaluation and its default
    # eval_every, as shipped (README)
    set:
      {learner.timesteps: 65360, learner.n_steps: 512, learner.eval_every: 10000,
       learner.eval_timing: in-rollout}
