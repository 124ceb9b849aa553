#!/usr/bin/env bash
# The main job: install, then a small but real reproduction of the paper's experiment
# (the `demo` preset: one GNG, 2 A0 and 2 A1 agents x 500 episodes) with figures, a report
# and a video of a learned A1 episode. Interrupted? Run it again: it resumes.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/soda-bench reproduce --preset demo --out "${1:-demo_out}"
