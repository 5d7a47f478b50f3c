# Figure 9 at the paper's transfer budget with the transfer variants side by side (the issue
# "HalfCheetah Figure 9 at the paper's transfer budget"), seed 5 of 10. Each teacher runs
# 196 epochs of 512 steps after the paper's 50,000 random samples (the task's default): 100,352
# planner samples, of which the paper's 100,000 are transferred; every learner runs 300,000 TRPO
# steps, evaluated as in fig9_10seeds_seeds*.yaml. On each of the two teachers (MB-TRPO's
# effective-action planner, MB-MF's random shooting), made once and shared: the paper's BC,
# DAgger as Nagabandi et al. (transfer.preset nagabandi-halfcheetah: 300 BC epochs, 3 x 2
# rollouts, TRPO from std 0.5), denoised labels (top-k), both. TRPO from scratch reads no
# teacher or transfer setting: its seeds 5-9 are fig9_transfer_trpo_5to9.yaml.
# 8 runs, 2 teachers.
#   mbtrpo sweep sweeps/fig9_transfer_seed5.yaml --out data/cheetah-fig9-transfer --resume
name: fig9_transfer_seed5
experiment: cheetah-fig9-transfer
description: HalfCheetah transfer variants at the paper's 100,000 transferred samples, shared teachers, seed 5
base:
  teacher: {epochs: 196, steps_per_epoch: 512}
  transfer: {samples: 100000}
  learner: {timesteps: 300000, eval_every: 20480, eval_episodes: 5}
grids:
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [5]
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [5]
    set: {transfer.preset: nagabandi-halfcheetah}
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [5]
    set: {transfer.labels: top-k}
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [5]
    set: {transfer.preset: nagabandi-halfcheetah, transfer.labels: top-k}
