#!/usr/bin/env bash
# Install, then run the main job on its embedded default.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m psg.selfcheck "$@"
