#!/usr/bin/env bash
# The main job: install, then run the demo (scripted and random episodes, with videos).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/soda-bench demo --out "${1:-demo_out}"
