#!/usr/bin/env bash
# Build everything (tools/setup.sh) and run the main job. Until the controller FMU exists the
# main job is the plant alone: tools/plant_demo.py drives dist/em_actuator.fmu and writes
# results/ (figures plant_*.png and plant_summary.md / .json).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash tools/setup.sh
echo "==> main job: tools/plant_demo.py (the plant FMU open loop)"
.venv/bin/python tools/plant_demo.py --fmu dist/em_actuator.fmu --out results
echo "==> results in $ROOT/results"
