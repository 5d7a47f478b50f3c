# Optuna (TPE) search over the number of transferred planner samples (and the clone's fixed
# log std) for MB-TRPO on Pothole. Objective: mean evaluation return over training (the area
# under the learning curve per evaluation). Budget: 8 trials, 2 at a time, median stopping.
name: tune_transfer
description: Transferred sample count and BC log std of MB-TRPO on Pothole, learning-curve area
task: pothole
method: mbtrpo
seed: 0
base:
  teacher: {epochs: 20}
  learner: {timesteps: 50000, eval_every: 5000, eval_episodes: 1}
search_space:
  transfer.samples: {type: int, low: 500, high: 10240, log: true}
  transfer.log_std: {type: float, low: -2.5, high: 0.0}
objective: {metric: eval_return_mean, mode: max}
budget: {trials: 8, max_concurrent: 2}
scheduler: {type: median, grace_period: 3}
