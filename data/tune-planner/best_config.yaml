# Best of search tune_planner: objective teacher_goals = 33.0 (max)
artifacts: true
device: auto
dynamics:
  batch_size: 512
  finetune_epochs: 5
  hidden_sizes:
  - 500
  - 500
  learning_rate: 0.001
  noise_std: 0.01
  planning_precision: float32
  pretrain_epochs: 60
effective_action:
  added_sequences: 36
  horizon: 4
  initial_sequences: 109
  max_replans: 4
  replanning: pool
experiment: tune_planner
learner:
  batch_size: 128
  cg_damping: 0.1
  cg_max_steps: 15
  critic_pretrain_epochs: 20
  critic_pretraining: false
  eval_episodes: 5
  eval_every: 10000
  gae_lambda: 0.95
  gamma: 0.99
  learning_rate: 0.001
  log_std_init: -1.0
  n_critic_updates: 10
  n_envs: 1
  n_steps: 2048
  net_arch:
  - 64
  - 64
  normalize_observations: true
  normalize_rewards: false
  target_kl: 0.01
  timesteps: 100000
method: eff-planner
random_shooting:
  horizon: 10
  num_sequences: 400
seed: 0
task: pothole
task_options: {}
teacher:
  aggregation: true
  epochs: 6
  pretrain_samples: null
  steps_per_epoch: 512
threads: 1
transfer:
  batch_size: 256
  epochs: 30
  learning_rate: 0.001
  log_std: -1.0
  samples: null
  validation_fraction: 0.1
