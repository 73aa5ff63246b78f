#!/usr/bin/env bash
# Install, then run the main job on its embedded default: record the paper's four
# scenarios from the emulated rig in virtual time (through the full byte path:
# PSoC frames, load cell over RDT/UDP, mocap over NatNet/UDP on 127.0.0.1) into
# data/demo, then summarise the dataset. Re-runnable: data/demo is made afresh.
# DEMO_SAMPLES sets the samples per scenario (default 1200, two minutes of rig time).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
OUT=data/demo
rm -rf "$OUT"
echo "psg demo: recording 4 emulated episodes into $OUT" >&2
.venv/bin/psg-collect --emulate --virtual-time --scenario all --samples "${DEMO_SAMPLES:-1200}" --out "$OUT" "$@"
.venv/bin/python -m psg.dataset check "$OUT"
.venv/bin/python -m psg.dataset info "$OUT"
cat >&2 <<'NEXT'
psg demo: done. Next (README, "First five minutes"):
  source .venv/bin/activate
  psg-collect --help
  python -m psg.train timegan --data data/demo --preset tiny --out runs/first
NEXT
