# README "Vectorised environments for the learner": the reduced Figure 8 runs of fig8_small.yaml
# (TRPO from scratch with the clone's initial std, MB-TRPO without critic pre-training: the
# defaults) with 8 environments of 256-step segments (learner.n_envs, learner.n_steps) in
# place of one 2048-step rollout. 6 runs, about 10 minutes on 2 cores.
#   mbtrpo sweep sweeps/fig8_small_vec.yaml --out data/fig8-small-vec --resume
name: fig8_small_vec
experiment: fig8-small-vec
description: Pothole MB-TRPO vs TRPO with 8 vectorised environments, 3 seeds
# learner.eval_timing in-rollout: the shipped runs' evaluation, from before the fix (README).
base:
  teacher: {epochs: 20}
  transfer: {samples: 10000}
  learner:
    {timesteps: 100000, eval_every: 10000, eval_episodes: 1, n_envs: 8, n_steps: 256,
     eval_timing: in-rollout}
grids:
  - tasks: [pothole]
    methods: [mbtrpo, trpo]
    seeds: [0, 1, 2]
