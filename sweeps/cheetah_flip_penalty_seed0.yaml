# The HalfCheetah teachers of data/cheetah-fig9-transfer run on their backs, and their clones
# carry that gait into TRPO (docs/findings/halfcheetah.md). This file makes the same teachers
# with the planners' reward penalised for each predicted step on its back (task_options
# flip_penalty: 10, the planners' alone: the environment and the learner's reward are
# HalfCheetah-v5's), at the paper's budget (196 epochs of 512 steps after 50,000 random samples;
# 100,000 transferred), and on each the transfer variants of fig9_transfer_seed0.yaml: the
# paper's BC, DAgger as Nagabandi et al., top-k labels, both. Seed 0. TRPO from scratch too:
# it reads no planner reward (its curve is fig9_transfer_trpo.yaml's), but the report compares
# runs of the same task options. 9 runs, 2 teachers; about as dear as fig9_transfer_seed0.yaml
# (2.6-3.7 CPU-hours measured) and one TRPO run (about 170-320 CPU-seconds).
#   mbtrpo sweep sweeps/cheetah_flip_penalty_seed0.yaml --out data/cheetah-flip-penalty --resume
name: cheetah_flip_penalty_seed0
experiment: cheetah-flip-penalty
description: HalfCheetah teachers whose planners are penalised for running on their backs, and their transfers, seed 0
base:
  task_options: {flip_penalty: 10}
  teacher: {epochs: 196, steps_per_epoch: 512}
  transfer: {samples: 100000}
  learner: {timesteps: 300000, eval_every: 20480, eval_episodes: 5}
grids:
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [0]
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [0]
    set: {transfer.preset: nagabandi-halfcheetah}
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [0]
    set: {transfer.labels: top-k}
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [0]
    set: {transfer.preset: nagabandi-halfcheetah, transfer.labels: top-k}
  - tasks: [halfcheetah]
    methods: [trpo]
    seeds: [0]
