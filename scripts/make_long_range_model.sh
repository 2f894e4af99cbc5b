#!/usr/bin/env bash
# Produce the shipped long-range ensemble (models/long_range) from scratch, dataset
# included, then calibrate and evaluate it on sets of its own seeds.
# Resumable: rerun after an interruption and finished steps are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
ACC=.venv/bin/acc
RIG=(--rig long_range --max-distance 100)
CENSORED=(--beyond-range-fraction 0.15 --no-lead-fraction 0.05)
start=$(date +%s)
$ACC dataset --out data/lr_train --count 16000 --seed 11 "${RIG[@]}" "${CENSORED[@]}" --quiet
$ACC train --preset long_range --data data/lr_train --out data/train_runs/long_range --seed 0
echo "long-range model trained in $(( $(date +%s) - start )) s (dataset included)"
if [ "${TRAIN_ONLY:-0}" = 1 ]; then exit 0; fi
# calibration on its own set, then held-out evaluation sets (seeds used nowhere else)
$ACC dataset --out data/lr_calib --count 3000 --seed 15 "${RIG[@]}" "${CENSORED[@]}" --quiet
$ACC calibrate --checkpoint data/train_runs/long_range --data data/lr_calib
mkdir -p src/acc_perception/acc_perception/models/long_range
cp data/train_runs/long_range/weights.safetensors data/train_runs/long_range/manifest.json \
   src/acc_perception/acc_perception/models/long_range/
$ACC dataset --out data/lr_test_id --count 3000 --seed 12 "${RIG[@]}" "${CENSORED[@]}" --quiet
$ACC dataset --out data/lr_test_ood --count 2000 --seed 13 "${RIG[@]}" \
  --vehicle firetruck --weather HardRainSunset --quiet
mkdir -p results/perception_long_range
$ACC evaluate --checkpoint long_range --data data/lr_test_id --ood-data data/lr_test_ood \
  --json results/perception_long_range/metrics.json \
  --predictions results/perception_long_range/predictions.csv \
  --plot results/perception_long_range/fig3.png
echo "long-range model produced, calibrated and evaluated in $(( $(date +%s) - start )) s"
