#!/bin/bash
# The runs behind the bit-for-bit check: $1 a source tree (its mbtrpo is imported), $2 an output
# directory. Run it on two trees, then: python analysis/compare_stores.py OUT_BEFORE OUT_AFTER
SRC=$1; OUT=$2
PY=${PYTHON:-.venv/bin/python}
run() { PYTHONPATH=$SRC $PY -m mbtrpo run --quiet --out $OUT "$@"; }
TINY="--set teacher.pretrain_samples=300 --set dynamics.pretrain_epochs=5 --set teacher.steps_per_epoch=128 --set learner.timesteps=2048 --set learner.n_steps=512 --set learner.eval_every=1024 --set learner.eval_episodes=2 --set transfer.epochs=3"
run --task pothole --method mbtrpo --epochs 2 $TINY --set experiment=tiny
run --task pothole --method mbmf --epochs 2 $TINY --set experiment=tiny --set learner.critic_pretraining=true
run --task pothole --method trpo $TINY --set experiment=tiny
run --task halfcheetah --method mbtrpo --epochs 1 $TINY --set experiment=tiny --set teacher.pretrain_samples=200 --set learner.timesteps=1024
run --task pothole --method rs-planner --epochs 3 --set experiment=tiny --set teacher.aggregation=false
# a Table I run: the table1_planners sweep's eff-planner seed 0 (30 epochs of 512 steps)
run --task pothole --method eff-planner --seed 0 --epochs 30 --set experiment=table1_fig4_fig6_fig7
