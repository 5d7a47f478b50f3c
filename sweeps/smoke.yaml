# A tiny sweep for tests and the demo: both planners and a learner, 2 seeds, seconds per trial.
name: smoke
description: Tiny pothole sweep (2 planners + mbtrpo, 2 seeds) for tests and the demo
base:
  teacher: {epochs: 2, steps_per_epoch: 64, pretrain_samples: 300}
  dynamics: {hidden_sizes: [32, 32], pretrain_epochs: 5, finetune_epochs: 2}
  random_shooting: {num_sequences: 50}
  effective_action: {initial_sequences: 20, added_sequences: 5, max_replans: 4}
  transfer: {epochs: 3}
  learner:
    timesteps: 512
    n_steps: 256
    batch_size: 64
    eval_every: 256
    eval_episodes: 1
    net_arch: [16, 16]
    critic_pretrain_epochs: 2
grids:
  - tasks: [pothole]
    methods: [rs-planner, eff-planner, mbtrpo]
    seeds: [0, 1]
