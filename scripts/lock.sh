#!/usr/bin/env bash
# Make the lock files the README's two commands install from (requirements/*.txt), with
# pip-tools' pip-compile: pip's own resolver, so the lock is what pip installs on this machine.
#   requirements/test.txt   the test extras (scripts/test.sh): the package, Ray, SB3, the tools
#   requirements/main.txt   the package alone (scripts/demo.sh), each version the test lock's
# Both hold the build backend for the editable install too (hatchling), so scripts/setup.sh
# builds without reaching for the newest one. pyproject.toml keeps ranges, for users who
# install soda_bench into an environment of their own.
#
# Run it after changing a dependency in pyproject.toml, or to move every pin to today's
# releases (--upgrade), then run scripts/test.sh. scripts/test.sh --latest tries the newest
# releases without the lock, to find the next upstream break on purpose.
# Usage: scripts/lock.sh [--upgrade]
set -euo pipefail
cd "$(dirname "$0")/.."
upgrade=()
case "${1:-}" in
  "") ;;
  --upgrade) upgrade=(--upgrade) ;;
  *) echo "usage: scripts/lock.sh [--upgrade]" >&2; exit 2 ;;
esac
python="${PYTHON:-python3}"
tools=$(mktemp -d "${TMPDIR:-/tmp}/soda-lock.XXXXXX")
trap 'rm -rf "$tools"' EXIT
"$python" -m venv "$tools"
"$tools/bin/python" -m pip install -q -c constraints.txt pip pip-tools==7.7.0
compile() {
  # --strip-extras: a lock used as pip constraints may not name extras. No index or
  # find-links lines: the machine's pip configuration says where packages come from.
  "$tools/bin/pip-compile" -q --strip-extras --allow-unsafe --no-emit-index-url \
    --no-emit-find-links --build-deps-for editable --constraint constraints.txt \
    "${upgrade[@]}" "$@" pyproject.toml
}
compile --extra test --output-file requirements/test.txt
compile --constraint requirements/test.txt --output-file requirements/main.txt
# torch resolves to this machine's CPU wheel, 2.13.0+cpu (constraints.txt says why). Locked as
# 2.13.0, which that wheel satisfies (a version without a local label matches any label) and
# which a machine without it can still find.
sed -i 's/^torch==2\.13\.0+cpu$/torch==2.13.0/' requirements/test.txt requirements/main.txt
echo "[lock] wrote requirements/test.txt ($(grep -c '==' requirements/test.txt) pins)" \
  "and requirements/main.txt ($(grep -c '==' requirements/main.txt) pins)"
