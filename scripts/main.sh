#!/usr/bin/env bash
# The main job: set up the workstation install and run `imuedge demo` — simulate two held-out AUV dives,
# export and quantize the shipped UGDN, check parity, stream a dive over CAN (slcan on a pty) at 100 Hz
# into the runtime, and write a report (out/demo/report.md + plots). About 4 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
echo "main.sh: installing imuedge and its workstation dependencies into .venv (a minute or two)" >&2
# a plain (not editable) install: setuptools' editable install of this layout prints a notice nobody can act on;
# pip's own lines (Collecting …, Installing …) are the progress of this step
.venv/bin/python -m pip install --progress-bar off ".[train]"
.venv/bin/imuedge build-native || echo "main.sh: no C compiler: the runtime runs its pure-Python path" >&2
.venv/bin/imuedge demo --out "${1:-out/demo}"
