#!/usr/bin/env bash
# Set up the workstation install and run the most end-to-end job that exists so far:
# the classical baselines on the real BROAD trials (or on DATA, the first argument).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA="${1:-../shared/data/broad}"
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[train]"
.venv/bin/imuedge baselines --data "$DATA"
