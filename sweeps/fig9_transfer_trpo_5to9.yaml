# TRPO from scratch beside the transfer variants of fig9_transfer_seed*.yaml, seeds 5-9, in the
# same experiment: the same settings as data/cheetah-fig9-10's TRPO runs (TRPO reads no teacher
# or transfer setting), run again here so that every learner of the store carries the behaviour
# columns (forward speed, pitch, share of steps flipped) that the gait counts read; the ten runs
# of data/cheetah-fig9-10 were made before those columns existed. The experiment name enters the
# run id, so these are new runs; their curves are data/cheetah-fig9-10's (deterministic: same
# settings, same seed). Measured cost of one such run on 2 cores: 324 s (fig9_10seeds_*.yaml):
# this file is about 1,600 CPU-seconds.
#   mbtrpo sweep sweeps/fig9_transfer_trpo_5to9.yaml --out data/cheetah-fig9-transfer --resume
name: fig9_transfer_trpo_5to9
experiment: cheetah-fig9-transfer
description: HalfCheetah TRPO from scratch, seeds 5-9, beside the transfer variants (behaviour columns)
base:
  teacher: {epochs: 196, steps_per_epoch: 512}
  transfer: {samples: 100000}
  learner: {timesteps: 300000, eval_every: 20480, eval_episodes: 5}
grids:
  - tasks: [halfcheetah]
    methods: [trpo]
    seeds: [5, 6, 7, 8, 9]
