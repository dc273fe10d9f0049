#!/usr/bin/env bash
# Set up the workstation install and run the most end-to-end job that exists so far (until
# `imuedge demo` lands): simulate a small AUV set (IMU + FOG reference + DVL, with all truth) and
# run the classical baselines on it. Pass a folder (e.g. ../shared/data/broad) to run the
# baselines on real recordings instead.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[train]"
if [ $# -ge 1 ]; then
  DATA="$1"
else
  DATA=data/sim_auv_small
  .venv/bin/imuedge sim generate --preset auv --sequences 6 --test-sequences 2 --minutes 5 --seed 0 --out "$DATA"
fi
.venv/bin/imuedge baselines --data "$DATA"
