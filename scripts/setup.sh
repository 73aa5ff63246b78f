#!/usr/bin/env bash
# Create .venv and install psg with its test extras. Idempotent: re-running
# rebuilds the native module incrementally (cargo's target/ is reused) and
# pip's cache keeps the large torch wheel to the first run.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
# Serialise concurrent builds of the native module (one target/ dir).
exec 9>"${TMPDIR:-/tmp}/psg-build.lock"
flock 9
.venv/bin/python -m pip install --quiet -e ".[test]"
