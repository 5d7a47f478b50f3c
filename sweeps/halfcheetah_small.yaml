# README "HalfCheetah end to end (reduced budget)": one seed at a budget that fits a laptop —
# 5000 random samples (the paper: 50,000), 10 teacher epochs (5120 planner steps, all cloned),
# 51,200 TRPO steps, 2 evaluation episodes every 10,000 — MB-TRPO and TRPO from scratch with
# sb3's initial std (log std 0), and TRPO from scratch with the clone's (log std -1, the
# default). 3 runs, about 6 minutes on 2 cores.
#   mbtrpo sweep sweeps/halfcheetah_small.yaml --out data/halfcheetah-small --resume
name: halfcheetah_small
experiment: halfcheetah-small
description: HalfCheetah MB-TRPO and TRPO, one seed, reduced budget
# learner.eval_timing in-rollout: the shipped runs' evaluation, from before the fix (README).
base:
  teacher: {epochs: 10, pretrain_samples: 5000}
  learner: {timesteps: 50000, eval_every: 10000, eval_episodes: 2, eval_timing: in-rollout}
grids:
  - tasks: [halfcheetah]
    methods: [mbtrpo, trpo]
    seeds: [0]
    set: {learner.log_std_init: 0.0}
  - tasks: [halfcheetah]
    methods: [trpo]
    seeds: [0]
