#!/usr/bin/env bash
# What a user who installs soda_bench gets must run: build the sdist, build a wheel from that
# sdist (so a file the sdist leaves out is missing from the wheel too), install the wheel into a
# fresh venv and, from a directory outside the source tree, run the smoke experiment with SODA
# A0, A1 and one stable-baselines3 agent (DQN: it reads baselines/dqn.yml from the package).
#
# Usage: scripts/package_check.sh [--full]
#   default  the fresh venv gets the wheel alone and borrows its dependencies from .venv
#            (scripts/setup.sh test installs them): no download, about a minute
#   --full   pip installs the wheel's dependencies into the fresh venv too (-c constraints.txt)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
venv="${SODA_BENCH_VENV:-.venv}"
full=0
case "${1:-}" in
  "") ;;
  --full) full=1 ;;
  *) echo "usage: scripts/package_check.sh [--full]" >&2; exit 2 ;;
esac
[ -x "$venv"/bin/python ] || { echo "[package] run scripts/setup.sh test first ($venv)" >&2; exit 2; }
# The fresh venvs use the interpreter .venv was made from, so that its packages fit them.
python=$("$venv"/bin/python -c 'import sys; print(sys._base_executable)')
tmp=$(mktemp -d "${TMPDIR:-/tmp}/soda-package-check.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
start=$SECONDS
say() { echo "[package] $* ($((SECONDS - start)) s)"; }

# 1. sdist, with hatchling (the build backend) in a venv of its own
"$python" -m venv "$tmp/build"
# the lock's hatchling (SODA_BENCH_LATEST=1: the newest)
if [ "${SODA_BENCH_LATEST:-0}" = 1 ]; then
  "$tmp/build/bin/python" -m pip install -q hatchling
else
  "$tmp/build/bin/python" -m pip install -q -c requirements/test.txt hatchling
fi
sdist=$("$tmp/build/bin/python" -c \
  'import sys, hatchling.build as b; print(b.build_sdist(sys.argv[1]))' "$tmp/dist")
sdist="$tmp/dist/$sdist"
say "built $(basename "$sdist")"
listing=$(tar -tzf "$sdist")
for f in baselines/*.yml assets/robot.xml assets/layouts/*.txt constraints.txt README.md; do
  if ! grep -qx "[^/]*/$f" <<<"$listing"; then
    echo "[package] the sdist lacks $f" >&2
    exit 1
  fi
done

# 2. the wheel, from the sdist alone
"$tmp/build/bin/python" -m pip wheel -q --no-deps --no-build-isolation -w "$tmp/dist" "$sdist"
wheel=$(ls "$tmp"/dist/soda_bench-*.whl)
say "built $(basename "$wheel") from the sdist"
"$tmp/build/bin/python" - "$wheel" <<'EOF'
import pathlib, sys, zipfile

names = set(zipfile.ZipFile(sys.argv[1]).namelist())
want = [f"soda_bench/baselines/{p.name}" for p in pathlib.Path("baselines").glob("*.yml")]
want += [f"soda_bench/assets/layouts/{p.name}" for p in pathlib.Path("assets/layouts").glob("*.txt")]
want.append("soda_bench/assets/robot.xml")
missing = [w for w in want if w not in names]
if missing:
    sys.exit(f"[package] the wheel lacks {missing}")
EOF

# 3. a fresh venv with the wheel
"$python" -m venv "$tmp/venv"
if [ "$full" = 1 ]; then
  "$tmp/venv/bin/python" -m pip install -q -c "$root/constraints.txt" -c "$root/requirements/test.txt" \
    "$wheel[sb3]"
else
  "$tmp/venv/bin/python" -m pip install -q --no-deps "$wheel"
  # .venv's site-packages after the venv's own: only its modules, not its .pth files, so its
  # editable soda_bench (the checkout) stays out of sight
  site=$("$tmp/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  "$venv"/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])' \
    >"$site/zz_borrowed_dependencies.pth"
fi
say "installed the wheel into a fresh venv"

# 4. the smoke experiment, from outside the source tree
mkdir "$tmp/run"
cd "$tmp/run"
"$tmp/venv/bin/python" - "$tmp/venv" <<'EOF'
import sys

import soda_bench

if not soda_bench.__file__.startswith(sys.argv[1]):
    sys.exit(f"[package] soda_bench imported from {soda_bench.__file__}, not the installed wheel")
EOF
# SB3 agents run on a primitive-step budget, and SODA's runs then get the same one. dqn steps
# 16 robots side by side (baselines/dqn.yml): 4800 = 16 x 2 episodes of 150 steps, and the
# SODA runs' 32 episodes of 150 (none reaches the goal: the route takes 271).
SODA_BENCH_CACHE="$tmp/cache" "$tmp/venv/bin/soda-bench" reproduce --preset smoke --out out \
  --agents soda-a0,soda-a1,dqn --set budget_steps=4800 --set max_episode_steps=150 \
  --set episodes=40 --quiet
say "ran the smoke experiment"
"$tmp/venv/bin/python" - <<'EOF'
import sqlite3
import sys
from pathlib import Path

out = Path("out")
for f in ("report.md", "results.sqlite", "figures/fig5_completion.png"):
    if not (out / f).is_file() or (out / f).stat().st_size == 0:
        sys.exit(f"[package] the smoke experiment wrote no {f}")
con = sqlite3.connect(out / "results.sqlite")
rows = dict(con.execute("SELECT condition, SUM(steps) FROM episodes GROUP BY condition"))
runs = dict(con.execute("SELECT condition, COUNT(*) FROM runs WHERE finished GROUP BY condition"))
# smoke: 2 finished runs of each agent, each of the 4800-step budget
if runs != {c: 2 for c in rows} or sorted(rows) != ["A0", "A1", "dqn"]:
    sys.exit(f"[package] finished runs per condition {runs}, primitive steps {rows}")
if any(steps != 2 * 4800 for steps in rows.values()):
    sys.exit(f"[package] primitive steps per condition {rows}, expected 2 x 4800 each")
EOF
say "ok: report, store, figures; two finished runs each of A0, A1 and dqn"
