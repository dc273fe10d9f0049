#!/usr/bin/env bash
# Train the shipped gyro denoisers one after another (each writes models/<name>/).
# Needs ../shared/data (BROAD, TUM-VI) and data/sim_auv (imuedge sim generate --preset auv --seed 0 --out data/sim_auv).
set -euo pipefail
cd "$(dirname "$0")/.."
for name in ugdn_broad gyros_net_broad ugdn_tumvi ugdn_sim_auv; do
  .venv/bin/imuedge train --config "configs/$name.yaml" --no-progress
done
