#!/usr/bin/env bash
# DPI-LSTM and its ablations (DPI-LSTM Table 2 rows) in both inference forms on one data set.
#   usage: scripts/train_dpi_models.sh CONFIG OUT_PREFIX [FORMS]
# e.g.     scripts/train_dpi_models.sh configs/dpi_lstm_sim_uav.yaml out/dpi_sim_uav "window stateful"
# Writes OUT_PREFIX_<variant>_<form>/ for variant in lstm, pi_lstm, d_lstm, dpi_lstm.
# RESIDUAL=true / false: the residual forms (the network corrects the window's Bias-INS preintegration) or the
# paper's (increments regressed from scratch); unset: as the config says (residual in configs/dpi_lstm_*.yaml).
# VARIANTS="dpi_lstm lstm": a subset, in that order.
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIG="$1"; PREFIX="$2"; FORMS="${3:-window stateful}"
RESIDUAL_FLAG=()
[ -n "${RESIDUAL:-}" ] && RESIDUAL_FLAG=(--set model.residual="$RESIDUAL")
declare -A FLAGS=([lstm]="false false" [pi_lstm]="false true" [d_lstm]="true false" [dpi_lstm]="true true")
for form in $FORMS; do
  for variant in ${VARIANTS:-lstm pi_lstm d_lstm dpi_lstm}; do
    set -- ${FLAGS[$variant]}
    .venv/bin/imuedge train --config "$CONFIG" --no-progress --out "${PREFIX}_${variant}_${form}" --set threads="${THREADS:-2}" \
      --set name="${variant}_${form}" --set model.form="$form" --set model.dual_branch="$1" --set loss.physics="$2" \
      "${RESIDUAL_FLAG[@]}"
  done
done
