#!/usr/bin/env bash
# The paper-reproduction campaign into sweeps/paper/ (resumable: re-run it and finished runs are skipped).
# Pass 1: the paper's follower (equation 1) on both firmware profiles, every experiment.
# Pass 2: our predictive follower: Tables 1 and 2 on both profiles, the figures on arducopter-4.7 only
#         (the paper's figures are of its own law; Tables 1 and 2 set the two firmware side by side).
set -e
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
JOBS=${JOBS:-2}
for g in table1 table2 fig12 fig14 fig15; do
  .venv/bin/followme sweep sweeps/$g.yaml --controller paper --jobs "$JOBS" --no-progress
done
for g in table1 table2; do
  .venv/bin/followme sweep sweeps/$g.yaml --controller predictive --jobs "$JOBS" --no-progress
done
for g in fig12 fig14 fig15; do
  .venv/bin/followme sweep sweeps/$g.yaml --controller predictive --firmware arducopter-4.7 --jobs "$JOBS" --no-progress
done
