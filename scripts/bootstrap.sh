#!/usr/bin/env bash
# Create .venv next to this repo and install the package with everything it needs (no ROS distro).
# Idempotent: a second run only re-installs the package itself. requirements-hydro.txt is the
# optional BEM extra (Capytaine), installed here so the tests of sealab_ros/hydro run in CI.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${SEALAB_VENV:-$ROOT/.venv}"
PYTHON="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV"
fi
# Build tools first: the package is built without isolation from these pinned versions.
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$ROOT/requirements-build.txt"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
    -r "$ROOT/requirements.txt" -r "$ROOT/requirements-ros.txt" -r "$ROOT/requirements-test.txt" \
    -r "$ROOT/requirements-hydro.txt"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation "$ROOT"
echo "sealab_ros installed in $VENV"
