# Figure 8 at the reduced budget of README "Transfer comparison on Pothole": teachers run 20
# epochs (3000 random + 10,240 planner samples) and transfer 10,000 samples; TRPO then trains
# 100,352 steps with one evaluation episode per protocol (deterministic and stochastic) every
# 10,000 steps. 3 seeds x {TRPO from scratch with the clone's initial std (log std -1, the
# default) and with sb3's (log std 0), MB-MF and MB-TRPO with critic pre-training, MB-TRPO
# without it (the default)}: 15 runs, about 35 minutes on 2 cores.
#   mbtrpo sweep sweeps/fig8_small.yaml --out data/fig8-small --resume
#   python analysis/transfer_metrics_table.py data/fig8-small --baseline "trpo (log std 0)"
name: fig8_small
experiment: fig8-small
description: Pothole MB-TRPO vs MB-MF vs TRPO at the reduced budget, 3 seeds (Fig 8)
# learner.eval_timing in-rollout: the shipped runs' evaluation, from before the fix (README).
base:
  teacher: {epochs: 20}
  transfer: {samples: 10000}
  learner: {timesteps: 100000, eval_every: 10000, eval_episodes: 1, eval_timing: in-rollout}
grids:
  - tasks: [pothole]
    methods: [mbtrpo, trpo]
    seeds: [0, 1, 2]
  - tasks: [pothole]
    methods: [mbmf, mbtrpo]
    seeds: [0, 1, 2]
    set: {learner.critic_pretraining: true}
  - tasks: [pothole]
    methods: [trpo]
    seeds: [0, 1, 2]
    set: {learner.log_std_init: 0.0}
