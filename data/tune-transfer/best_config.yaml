# Best of search tune_transfer: objective jumpstart = 15.296586354573568 (max), the mean over seeds 0, 1, 2; the configuration of seed 0 (--set seed=N for another)
artifacts: true
checkpoints:
  enabled: true
  learner_updates: 10
  teacher_epochs: 1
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
  added_sequences: 10
  horizon: 10
  initial_sequences: 100
  max_replans: 30
  replanning: pool
experiment: tune_transfer
learner:
  batch_size: 128
  cg_damping: 0.1
  cg_max_steps: 15
  critic_pretrain_epochs: 20
  critic_pretraining: false
  eval_episodes: 10
  eval_every: 10240
  eval_timing: after-update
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
  timesteps: 0
method: mbtrpo
random_shooting:
  horizon: 10
  num_sequences: 400
seed: 0
task: pothole
task_options: {}
teacher:
  aggregation: true
  epochs: 20
  label_temperature: 1.0
  label_top_k: 10
  pretrain_samples: null
  steps_per_epoch: 512
threads: 1
transfer:
  batch_size: 256
  behaviour_filter: null
  dagger_action_noise: 0.0
  dagger_epochs: null
  dagger_iterations: 0
  dagger_rollouts: 2
  epochs: 162
  labels: weighted
  learning_rate: 0.001
  log_std: -1.0
  samples: 4382
  validation_fraction: 0.1
  weight_decay: 0.0
