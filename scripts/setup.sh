#!/usr/bin/env bash
# Create .venv and install soda_bench with the given extras; install the system OpenGL
# libraries for headless rendering (EGL, OSMesa) when they are missing and apt-get can.
# Usage: scripts/setup.sh [EXTRAS]     e.g. scripts/setup.sh test
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
python="${PYTHON:-python3}"

have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
if [ "$(uname -s)" = Linux ] && ! have_lib 'libEGL.so' && ! have_lib 'libOSMesa.so'; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    echo "[setup] installing libegl1 and libosmesa6 for headless rendering"
    apt-get update -qq && apt-get install -y -qq libegl1 libosmesa6 >/dev/null
  else
    echo "[setup] warning: neither libEGL nor libOSMesa found; rendering will fail." >&2
    echo "[setup] install one: sudo apt-get install -y libegl1 (or libosmesa6)" >&2
  fi
fi

if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv"
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
spec="."
[ -n "$extras" ] && spec=".[$extras]"
echo "[setup] pip install -e '$spec'"
.venv/bin/python -m pip install -q -c constraints.txt -e "$spec"
