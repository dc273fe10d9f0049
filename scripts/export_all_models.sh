#!/usr/bin/env bash
# Export, quantize and parity-check every model shipped in models/ (or the NAMEs given) into models/NAME/onnx/
# (model directories the runtime loads without torch; parity.json beside each manifest).
# Usage: scripts/export_all_models.sh [NAME ...]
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
# A model with a cross-validation in docs/cv/NAME.json ships what its margin gate chooses there (`export --cv`: the
# network, its calibration or its per-axis scale alone where one beats the best classical pipeline by a margin, else
# that classical pipeline, named in the manifest with the gate's words); every other model must pass the deploy gate
# on its own test split.
ALLOW_WORSE=""
if [ $# -gt 0 ]; then dirs=(); for n in "$@"; do dirs+=("models/$n/"); done; else dirs=(models/*/); fi
for dir in "${dirs[@]}"; do
  name=$(basename "$dir")
  [ -f "$dir/checkpoint.pt" ] || continue
  data=$(data_for "$name")
  out="$dir/onnx"
  rm -rf "$out"
  allow=""
  case " $ALLOW_WORSE " in *" $name "*) allow="--allow-worse" ;; esac
  cv=""
  [ -f "docs/cv/$name.json" ] && cv="--cv docs/cv/$name.json"
  # BROAD: the pipelines that need no training, VQF 9D among them, cross-validated on UGDN's folds
  # (docs/cv/broad_classical.json, `imuedge cv --classical-only`) beat every network row UGDN's own cross-validation
  # scored (docs/cv/ugdn_broad.json); Gyros-Net's network rows were not cross-validated
  # The per-axis scale (docs/cv/gyro_scale_broad.json) is BROAD's 6D directory, for a vehicle without a usable
  # magnetometer: the margin gate ships the scale where it beats rest calibration → VQF 6D, else that
  case "$name" in
    gyro_scale_broad) cv="--cv docs/cv/gyro_scale_broad.json --no-magnetometer" ;;
    *_broad) cv="--cv docs/cv/broad_classical.json --form identity" ;;
  esac
  .venv/bin/imuedge export --model "$dir" --out "$out" $allow $cv
  .venv/bin/imuedge quantize --model "$out" --calibration-data "$data" --test-data "$data"
  .venv/bin/imuedge parity --model "$out" --data "$data" --json > "$out/parity.json"
  .venv/bin/python -c "import json,sys; from imuedge.export.parity import format_parity_report as f; print(f(json.load(open(sys.argv[1]))))" "$out/parity.json"
done
