# Figure 9 at the paper's transfer budget, a reading at 3 seeds: to run only once
# data/cheetah-fig9-10 holds its 10 seeds per method at today's budget (issue: Figure 9 at ten
# seeds). Each teacher runs 196 epochs of 512 steps after the paper's 50,000 random samples:
# 100,352 planner samples, of which the paper's 100,000 are transferred; every learner runs the
# same 300,000 TRPO steps, evaluated as in fig9_10seeds_seeds*.yaml. TRPO from scratch reads no
# teacher setting: its runs are those of fig9_10seeds (the same run ids, listed as finished
# against that store). Cost, `mbtrpo sweep sweeps/fig9_budget100k.yaml --out
# data/cheetah-fig9-10 --dry-run`: see docs/findings/halfcheetah.md ("The paper's transfer
# budget: its cost").
#   mbtrpo sweep sweeps/fig9_budget100k.yaml --out data/cheetah-fig9-10 --resume
name: fig9_budget100k
experiment: cheetah-fig9-10
description: HalfCheetah MB-MF / MB-TRPO at the paper's 100,000 transferred samples, 3 seeds (Fig 9 budget reading)
base:
  teacher: {epochs: 196, steps_per_epoch: 512}
  transfer: {samples: 100000}
  learner: {timesteps: 300000, eval_every: 20480, eval_episodes: 5}
grids:
  - tasks: [halfcheetah]
    methods: [mbmf, mbtrpo, trpo]
    seeds: [0, 1, 2]
