#!/usr/bin/env bash
# Set up a virtual environment with every extra, lint, and run the whole test suite.
# Tests that need the shared BROAD / TUM-VI recordings skip (and say why) when ../shared/data is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[train,dev,cluster]"
# the compiled per-sample path (a C compiler; without one the runtime runs its pure-Python path, and says so)
.venv/bin/imuedge build-native || echo "test.sh: no compiled per-sample path; its tests skip" >&2
.venv/bin/ruff check .   # lint (pyproject [tool.ruff]) before the tests
.venv/bin/python -m pytest "$@"
