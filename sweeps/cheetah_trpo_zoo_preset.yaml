# A piece of cheetah_trpo_zoo.yaml (the same experiment name, so the same run ids): TRPO from
# scratch on HalfCheetah for 1M steps with rl-baselines3-zoo's tuned hyperparameters
# (learner.preset: zoo-halfcheetah), 3 seeds; about 30 minutes on 2 cores. The full file's
# --resume then runs only the other 3 (this project's defaults).
#   mbtrpo sweep sweeps/cheetah_trpo_zoo_preset.yaml --out data/cheetah-trpo-zoo --resume
name: cheetah_trpo_zoo_preset
experiment: cheetah-trpo-zoo
description: HalfCheetah TRPO, 1M steps, 3 seeds, zoo preset
# learner.eval_timing in-rollout: the shipped runs' evaluation, from before the fix (README).
base:
  learner: {timesteps: 1000000, eval_every: 50000, eval_episodes: 10, eval_timing: in-rollout}
grids:
  - tasks: [halfcheetah]
    methods: [trpo]
    seeds: [0, 1, 2]
    set: {learner.preset: zoo-halfcheetah}
