#!/usr/bin/env bash
# Install everything, then run every test: the Rust core (no Python needed)
# and the Python suite against the freshly built native module.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo test --workspace --exclude psg_py --release
.venv/bin/python -m pytest -q "$@"
