# The best transfer setting of the search sweeps/tune_transfer.yaml (data/tune-transfer: 24
# trials on seeds 0-2, objective the jumpstart, i.e. the learner's first evaluation return;
# best: the return-weighted labels, no DAgger, 162 BC epochs, the 4,382 most recent planner
# transitions, jumpstart 15.3 over seeds 0-2), checked on seeds the search never saw (3-9) at
# the Figure 8 budget, as a transfer variant beside those of data/fig8-transfer (the same base,
# the same shared teachers): its Figure 8 claims against TRPO and against the paper's BC are
# judged by the report's rule (`mbtrpo report data/fig8-transfer --baseline trpo` and
# `--baseline mbtrpo`).
#   mbtrpo sweep sweeps/fig8_tuned_transfer.yaml --out data/fig8-transfer --resume
name: fig8_tuned_transfer
experiment: fig8-transfer
description: Pothole MB-TRPO with the searched transfer (weighted labels, 162 epochs, 4,382 samples) on fresh seeds 3-9
base:
  teacher: {epochs: 20}
  transfer: {samples: 4382, epochs: 162, labels: weighted}
  learner: {timesteps: 100000, eval_every: 10240, eval_episodes: 10}
grids:
  - tasks: [pothole]
    methods: [mbtrpo]
    seeds: [3, 4, 5, 6, 7, 8, 9]
