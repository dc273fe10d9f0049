#!/usr/bin/env bash
# Retrain everything shipped in models/ (and the DPI-LSTM ablations into out/). About 1.5 h on 2 cores.
# Needs ../shared/data (BROAD, TUM-VI); makes the simulated sets if they are missing.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -f data/sim_auv/split.json ] || .venv/bin/imuedge sim generate --preset auv --seed 0 --out data/sim_auv
[ -f data/sim_uav/split.json ] || .venv/bin/imuedge sim generate --preset uav --seed 1 --out data/sim_uav
for name in ugdn_broad gyros_net_broad gyro_scale_broad ugdn_tumvi ugdn_sim_auv; do
  .venv/bin/imuedge train --config "configs/$name.yaml" --no-progress
done
RESIDUAL=true scripts/train_dpi_models.sh configs/dpi_lstm_sim_uav.yaml out/dpi_sim_uav_residual "window stateful"
RESIDUAL=false scripts/train_dpi_models.sh configs/dpi_lstm_sim_uav.yaml out/dpi_sim_uav "window stateful"
for form in window stateful; do  # shipped: the residual DPI-LSTM (the cross-check against Bias INS is in the README)
  rm -rf "models/dpi_lstm_${form}_sim_uav"
  mkdir -p "models/dpi_lstm_${form}_sim_uav"
  cp "out/dpi_sim_uav_residual_dpi_lstm_${form}"/{checkpoint.pt,config.yaml,metrics.json} "models/dpi_lstm_${form}_sim_uav/"
done
