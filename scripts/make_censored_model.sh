#!/usr/bin/env bash
# Produce a censored ensemble of the default rig from scratch, dataset included, then
# calibrate and evaluate it. The training set holds, next to the paper's 1-25 m leads,
# far leads at 25-75 m (labelled "d > 25 m") and empty frames (labelled "no lead"): the
# censored training of docs/perception_range.md.
#
#   scripts/make_censored_model.sh            # compact_censored, the previous default
#   VARIANT=v2 scripts/make_censored_model.sh # compact_censored_v2, the shipped default:
#                                             # twice the training pairs (41,412, seed 31)
#                                             # and 10 epochs
#
# Both share the calibration and held-out sets (their seeds are used nowhere else).
# Resumable: rerun after an interruption and finished steps are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
ACC=.venv/bin/acc
CENSORED=(--beyond-range-fraction 0.2 --no-lead-fraction 0.1)
case "${VARIANT:-}" in
  "")  NAME=compact_censored; TRAIN=data/train_censored; COUNT=20706; SEED=1; EPOCHS=()
       RUN=data/train_runs/compact_censored; RESULTS=results/perception_censored ;;
  v2)  NAME=compact_censored_v2; TRAIN=data/train_censored_41k; COUNT=41412; SEED=31
       EPOCHS=(--epochs 10); RUN=data/train_runs/compact_censored_41k
       RESULTS=results/perception_censored_v2 ;;
  *)   echo "unknown VARIANT=$VARIANT (empty or v2)" >&2; exit 2 ;;
esac
start=$(date +%s)
$ACC dataset --out "$TRAIN" --count "$COUNT" --seed "$SEED" "${CENSORED[@]}" --quiet
$ACC train --preset compact --data "$TRAIN" --out "$RUN" --seed 0 "${EPOCHS[@]}"
echo "$NAME trained in $(( $(date +%s) - start )) s (dataset included)"
if [ "${TRAIN_ONLY:-0}" = 1 ]; then exit 0; fi
# calibration on its own set (neither training nor test data)
$ACC dataset --out data/calib_censored --count 3000 --seed 25 "${CENSORED[@]}" --quiet
$ACC calibrate --checkpoint "$RUN" --data data/calib_censored
mkdir -p "src/acc_perception/acc_perception/models/$NAME"
cp "$RUN/weights.safetensors" "$RUN/manifest.json" "src/acc_perception/acc_perception/models/$NAME/"
# held-out evaluation sets
$ACC dataset --out data/test_censored --count 4000 --seed 22 "${CENSORED[@]}" --quiet
$ACC dataset --out data/test_ood_22 --count 4000 --seed 23 --vehicle firetruck \
  --weather HardRainSunset --quiet
$ACC dataset --out data/test_traj_22 --count 200 --seed 24 --trajectory --quiet
mkdir -p "$RESULTS"
$ACC evaluate --checkpoint "$NAME" --data data/test_censored --ood-data data/test_ood_22 \
  --trajectory-data data/test_traj_22 \
  --json "$RESULTS/metrics.json" \
  --predictions "$RESULTS/predictions.csv" \
  --plot "$RESULTS/fig3.png"
echo "$NAME produced, calibrated and evaluated in $(( $(date +%s) - start )) s"
