# TRPO warm-started from the clone's weights and log std, its observation normaliser started
# fresh (transfer.observation_statistics: fresh) instead of at the teacher's statistics: on the
# shared teachers of fig9_transfer_seed{3..9}.yaml, the paper's BC and top-k labels, both
# planners. analysis/what_turns_the_learner.py found, on seeds 0-2's 12 BC and top-k clones,
# 11 of 12 such learners upright, all 12 above their runs as made and 8 of 12 above every TRPO
# run from scratch (docs/findings/halfcheetah.md);
# this file makes them runs of the store. Seeds 0-2 are not in it: their shared teachers were
# written by older code (a26bca7), which a run of this file's code does not take (it would make
# the teacher again, 1-2 CPU-hours each); analysis/what_turns_the_learner.py --modes weights
# retrains their kept clones the same way (data/cheetah-warm-start). Run one seed at a time,
# after that seed's fig9_transfer file has made its teachers (else this file's first runs make
# them):
#   mbtrpo sweep sweeps/fig9_fresh_statistics.yaml --out data/cheetah-fig9-transfer --resume --only seed=3
# 4 runs per seed on existing teachers, each about as dear as a BC variant (170-260 CPU-s).
name: fig9_fresh_statistics
experiment: cheetah-fig9-transfer
description: HalfCheetah transfer with TRPO's observation normaliser started fresh, seeds 3-9
base:
  teacher: {epochs: 196, steps_per_epoch: 512}
  transfer: {samples: 100000, observation_statistics: fresh}
  learner: {timesteps: 300000, eval_every: 20480, eval_episodes: 5}
grids:
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [3, 4, 5, 6, 7, 8, 9]
  - tasks: [halfcheetah]
    methods: [mbtrpo, mbmf]
    seeds: [3, 4, 5, 6, 7, 8, 9]
    set: {transfer.labels: top-k}
