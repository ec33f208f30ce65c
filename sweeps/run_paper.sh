#!/usr/bin/env bash
# The paper-reproduction campaign: paper controller first, then predictive; resumable (re-run it).
set -e
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
JOBS=${JOBS:-2}
for ctl in paper predictive; do
  for g in table1 table2 fig12 fig14 fig15; do
    .venv/bin/followme sweep sweeps/$g.yaml --controller $ctl --jobs "$JOBS" --no-progress
  done
done
