#!/usr/bin/env bash
# Produce the shipped censored ensemble (models/compact_censored) from scratch, dataset
# included, then calibrate and evaluate it. The training set holds, next to the paper's 1-25 m
# leads, far leads at 25-75 m (labelled "d > 25 m") and empty frames (labelled "no
# lead"): the censored training of docs/perception_range.md.
# Resumable: rerun after an interruption and finished steps are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
ACC=.venv/bin/acc
CENSORED=(--beyond-range-fraction 0.2 --no-lead-fraction 0.1)
start=$(date +%s)
$ACC dataset --out data/train_censored --count 20706 --seed 1 "${CENSORED[@]}" --quiet
$ACC train --preset compact --data data/train_censored --out data/train_runs/compact_censored --seed 0
echo "censored model trained in $(( $(date +%s) - start )) s (dataset included)"
if [ "${TRAIN_ONLY:-0}" = 1 ]; then exit 0; fi
# calibration on its own set (neither training nor test data), seeds used nowhere else
$ACC dataset --out data/calib_censored --count 3000 --seed 25 "${CENSORED[@]}" --quiet
$ACC calibrate --checkpoint data/train_runs/compact_censored --data data/calib_censored
mkdir -p src/acc_perception/acc_perception/models/compact_censored
cp data/train_runs/compact_censored/weights.safetensors \
   data/train_runs/compact_censored/manifest.json \
   src/acc_perception/acc_perception/models/compact_censored/
# held-out evaluation sets
$ACC dataset --out data/test_censored --count 4000 --seed 22 "${CENSORED[@]}" --quiet
$ACC dataset --out data/test_ood_22 --count 4000 --seed 23 --vehicle firetruck \
  --weather HardRainSunset --quiet
$ACC dataset --out data/test_traj_22 --count 200 --seed 24 --trajectory --quiet
mkdir -p results/perception_censored
$ACC evaluate --checkpoint compact_censored --data data/test_censored --ood-data data/test_ood_22 \
  --trajectory-data data/test_traj_22 \
  --json results/perception_censored/metrics.json \
  --predictions results/perception_censored/predictions.csv \
  --plot results/perception_censored/fig3.png
echo "censored model produced, calibrated and evaluated in $(( $(date +%s) - start )) s"
