# Optuna (TPE) search over the transfer of MB-TRPO on Pothole, at the Figure 8 budget's teacher
# (20 epochs: 3000 random + 10,240 planner samples): the labels cloned, DAgger, the BC epochs, the
# transferred samples and the clone's log std. Each trial only clones and measures what reached
# the learner (learner.timesteps 0: no TRPO update), on 3 seeds; its objective is the mean over
# them. The search changes no teacher setting, so `mbtrpo tune` first makes the 3 seeds'
# teachers (eff-planner runs, 2 at a time) and every trial takes them from the store.
#
# Objective: jumpstart, the learner's step-0 evaluation (deterministic, 10 episodes), i.e. the
# policy TRPO starts from, scored as TRPO's later evaluations and TRPO from scratch's step 0 are:
# Taylor & Stone's jumpstart, the transfer metric the Figure 8 findings report. On Pothole (one
# start state, deterministic dynamics) clone_return, the clone played from the teacher's start
# states, is the same episode to within float rounding (tests/test_tune_transfer.py), so the
# two rank trials alike; jumpstart is the one defined for every method, TRPO's baseline too.
# It is never NaN and it is in return units, where each step in a pothole costs -100: a clone
# that keeps out of the potholes scores far above one that reaches the goal a little sooner,
# which is what the teacher has to pass on. clone_retention divides by the teacher's return:
# NaN where that is <= 0 and unstable where it is small, so not the objective here.
# transfer.log_std is not searched: it does not move the deterministic objective (BC fits the
# mean by squared error; the std enters only the stochastic protocol and TRPO's exploration).
#
# Budget: 24 trials, 2 at a time, no scheduler (one report per trial: nothing to stop on).
# Cost on 2 free cores: the 3 teachers, ~2-4 CPU-min each, in 2 rounds: ~5-8 min. Then 72
# clone-only runs of ~20-40 s, plus up to ~11 s per DAgger iteration (the planner labels every
# state the clone visits) and ~15 s per 300-epoch fit of 10,240 pairs (each DAgger refit too):
# ~50 s on average, ~2 min in the corner (3 iterations, 300 epochs, 10,240 samples): ~30 min.
# About 40 min in all (~30 once the teachers exist); up to ~75 min if TPE settles in that corner.
#   mbtrpo tune sweeps/tune_transfer.yaml --out data/tune-transfer
name: tune_transfer
description: MB-TRPO transfer on Pothole (labels, DAgger, BC epochs, samples), jumpstart over 3 seeds
task: pothole
method: mbtrpo
seeds: [0, 1, 2]
base:
  teacher: {epochs: 20}
  learner: {timesteps: 0, eval_episodes: 10}
search_space:
  transfer.labels: {type: categorical, choices: [executed, top-k, weighted]}
  transfer.dagger_iterations: {type: int, low: 0, high: 3}
  transfer.epochs: {type: int, low: 10, high: 300, log: true}
  transfer.samples: {type: int, low: 1000, high: 10240, log: true}
objective: {metric: jumpstart, mode: max}
budget: {trials: 24, max_concurrent: 2}
scheduler: {type: none}
