# Figure 5: the HalfCheetah planners (paper Section IV.A), model pretrained on 50,000 samples.
name: fig5
description: HalfCheetah planners and TRPO, 3 seeds (Fig 5)
base:
  teacher: {epochs: 30, steps_per_epoch: 512}
grids:
  - tasks: [halfcheetah]
    methods: [rs-planner, eff-planner]
    seeds: [0, 1, 2]
  - tasks: [halfcheetah]
    methods: [trpo]
    seeds: [0, 1, 2]
    # 50,000 + 30 x 512 real samples; the earlier evaluation and its default
    # eval_every, as shipped (README)
    set:
      {learner.timesteps: 65360, learner.n_steps: 512, learner.eval_every: 10000,
       learner.eval_timing: in-rollout}
