# Optuna (TPE) search over the effective-action planner's constants (K, v, Y, H) on Pothole.
# Objective: goals reached over the teacher's epochs. Budget: 12 trials, 2 at a time; ASHA stops
# poor trials after 2 epochs. About 10 minutes on two cores.
name: tune_planner
description: Effective-action planner constants (K, v, Y, H) on Pothole, goals reached
task: pothole
method: eff-planner
seed: 0
base:
  teacher: {epochs: 6}
search_space:
  effective_action.initial_sequences: {type: int, low: 20, high: 400, log: true}
  effective_action.added_sequences: {type: int, low: 1, high: 50, log: true}
  effective_action.max_replans: {type: int, low: 0, high: 60}
  effective_action.horizon: {type: int, low: 3, high: 20}
objective: {metric: teacher_goals, mode: max}
budget: {trials: 12, max_concurrent: 2}
scheduler: {type: asha, grace_period: 2, reduction_factor: 2}
