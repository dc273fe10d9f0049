#!/usr/bin/env bash
# DPI-LSTM and its ablations (DPI-LSTM Table 2 rows) in both inference forms on one data set.
#   usage: scripts/train_dpi_models.sh CONFIG OUT_PREFIX [FORMS]
# e.g.     scripts/train_dpi_models.sh configs/dpi_lstm_sim_uav.yaml out/dpi_sim_uav "window stateful"
# Writes OUT_PREFIX_<variant>_<form>/ for variant in lstm, pi_lstm, d_lstm, dpi_lstm.
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIG="$1"; PREFIX="$2"; FORMS="${3:-window stateful}"
for form in $FORMS; do
  for variant in "lstm false false" "pi_lstm false true" "d_lstm true false" "dpi_lstm true true"; do
    set -- $variant
    .venv/bin/imuedge train --config "$CONFIG" --no-progress --out "${PREFIX}_$1_${form}" --set threads="${THREADS:-2}" \
      --set name="$1_${form}" --set model.form="$form" --set model.dual_branch="$2" --set loss.physics="$3"
  done
done
