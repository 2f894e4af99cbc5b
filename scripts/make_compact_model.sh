#!/usr/bin/env bash
# Produce the shipped `compact` ensemble (the paper's labels only) from scratch, dataset included, and evaluate it.
# Resumable: rerun after an interruption and finished steps are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
ACC=.venv/bin/acc
start=$(date +%s)
$ACC dataset --out data/train --count 20706 --seed 1
$ACC train --preset compact --data data/train --out data/train_runs/compact --seed 0
mkdir -p src/acc_perception/acc_perception/models/compact
cp data/train_runs/compact/weights.safetensors data/train_runs/compact/manifest.json \
   src/acc_perception/acc_perception/models/compact/
echo "default model produced in $(( $(date +%s) - start )) s"
# held-out evaluation sets, other seeds than training
$ACC dataset --out data/test_id --count 4000 --seed 2
$ACC dataset --out data/test_ood --count 4000 --seed 3 --vehicle firetruck --weather HardRainSunset
$ACC dataset --out data/test_traj --count 200 --seed 4 --trajectory
# post-hoc variance calibration on its own set (neither training nor test data)
$ACC dataset --out data/calib --count 2000 --seed 5
$ACC calibrate --data data/calib
mkdir -p results/perception
$ACC evaluate --data data/test_id --ood-data data/test_ood --trajectory-data data/test_traj \
  --json results/perception/metrics.json --predictions results/perception/predictions.csv \
  --plot results/perception/fig3.png
