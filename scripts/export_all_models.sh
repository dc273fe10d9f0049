#!/usr/bin/env bash
# Export, quantize and parity-check every model shipped in models/ into models/NAME/onnx/
# (model directories the runtime loads without torch; parity.json beside each manifest).
# Needs ../shared/data (BROAD, TUM-VI) and the simulated sets (scripts/train_all_models.sh makes them).
set -euo pipefail
cd "$(dirname "$0")/.."
data_for() {
  case "$1" in
    *_broad) echo ../shared/data/broad ;;
    *_tumvi) echo ../shared/data/tumvi ;;
    *_sim_auv) echo data/sim_auv ;;
    *_sim_uav) echo data/sim_uav ;;
  esac
}
for dir in models/*/; do
  name=$(basename "$dir")
  [ -f "$dir/checkpoint.pt" ] || continue
  data=$(data_for "$name")
  out="$dir/onnx"
  rm -rf "$out"
  .venv/bin/imuedge export --model "$dir" --out "$out"
  .venv/bin/imuedge quantize --model "$out" --calibration-data "$data" --test-data "$data"
  .venv/bin/imuedge parity --model "$out" --data "$data" --json > "$out/parity.json"
  .venv/bin/python -c "import json,sys; from imuedge.export.parity import format_parity_report as f; print(f(json.load(open(sys.argv[1]))))" "$out/parity.json"
done
