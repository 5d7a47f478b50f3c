# The whole readings sweep (the paper's open choices one at a time around the defaults): the
# three pieces below, each sized to finish in about an hour on 2 cores, as one file for a
# machine with more time or cores. 66 runs; data/readings holds all of them.
#   mbtrpo sweep sweeps/readings.yaml --out data/readings --resume     # nothing left to run
#   mbtrpo report data/readings --out results/readings-report          # readings.md
name: readings_all
description: The paper's open choices one at a time, Table I planners and Pothole transfer
include: [readings_planners.yaml, readings_transfer.yaml, readings_transfer_more.yaml]
