#!/usr/bin/env bash
# Install with the test extras, lint, check formatting, type-check the package, build the docs
# site (warnings are errors), run the default (not slow) tests.
# Extra arguments go to pytest, e.g. scripts/test.sh -m slow
#   --latest (first): install the newest releases pyproject.toml allows instead of the lock
#   (requirements/test.txt), into .venv-latest, to find the next upstream break on purpose.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = --latest ]; then
  shift
  # A venv of its own, so that the locked .venv stays what the lock says.
  exec env SODA_BENCH_LATEST=1 SODA_BENCH_VENV=.venv-latest bash scripts/test.sh "$@"
fi
venv="${SODA_BENCH_VENV:-.venv}"
bash scripts/setup.sh test
"$venv"/bin/ruff check .
"$venv"/bin/ruff format --check .
"$venv"/bin/mypy          # [tool.mypy] in pyproject.toml: the package, the public API strictly
# mkdocs.yml: docs/ and the API reference, into site/. Not --quiet: it hides the warning for a
# page left out of the nav, so --strict let one through.
"$venv"/bin/mkdocs build --strict
# -n auto: one pytest-xdist worker a core (CI's 2 cores: about half the serial time); a test
# file's tests may run in any order and on any worker. `scripts/test.sh -n 0` runs them in one.
"$venv"/bin/python -m pytest -q -n auto "$@"
# The package as a user installs it: sdist, a wheel built from it, a fresh venv, the smoke
# experiment outside the checkout (about 1.5 min on 2 cores).
bash scripts/package_check.sh
