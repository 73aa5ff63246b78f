#!/usr/bin/env bash
# Create .venv and install psg with its test extras. Idempotent: re-running
# rebuilds the native module incrementally (cargo's target/ is reused) and
# pip's cache keeps the large torch wheel to the first run. Each step says what
# it does: the first install takes minutes and must not look hung.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
say() { echo "psg setup: $*" >&2; }
if [ ! -x .venv/bin/python ]; then
    say "creating .venv with $("$PY" --version 2>&1)"
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
# Serialise concurrent builds of the native module (one target/ dir).
exec 9>"${TMPDIR:-/tmp}/psg-build.lock"
flock 9
if .venv/bin/python -c "import psg._psg_io, torch" 2>/dev/null; then
    say "updating psg in .venv (rebuilds the Rust extension if it changed)"
    .venv/bin/python -m pip install --quiet -e ".[test]"
else
    say "installing psg and its dependencies into .venv: the first time takes several minutes"
    say "(torch is the large one; the Rust extension is compiled by maturin). pip's progress follows."
    .venv/bin/python -m pip install --progress-bar on -e ".[test]" | grep --line-buffered -E "^(Collecting|Downloading|Using cached|Building|Successfully|Installing)" || true
    .venv/bin/python -c "import psg._psg_io, torch" || { say "the install failed: see pip's output above"; exit 1; }
fi
say "ready: run 'source .venv/bin/activate' to use psg-collect and python -m psg... from this shell"
