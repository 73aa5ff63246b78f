#!/usr/bin/env bash
# Prove the GPU path in a few minutes: CUDA tests, steps/s of each model at its paper preset, a short
# TTGAN quality run on Sines with its scores, and the projected wall time of each full paper preset.
#
#   scripts/gpu-check.sh [--device cuda|cpu] [--minutes M]      (defaults: cuda, 6)
#
# Prints one line per step and ends with one JSON line (also in gpu-check.json). Runs from a plain
# source tree: no install, no Rust, no network, no native module needed. Writes under $OUT/gpu-check
# when OUT is set, else gpu-check-out/ here (git-ignored). `--device cpu --minutes 1` runs the same
# steps at tiny sizes (CI). Exit status: 0 when every step passed within the budget.
# The steps are in scripts/gpu_check.py.
set -uo pipefail
GPU_CHECK_T0=$(date +%s.%N)
export GPU_CHECK_T0
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
export PYTHONPATH="$ROOT/python${PYTHONPATH:+:$PYTHONPATH}"
if [ -n "${PYTHON:-}" ]; then PY=$PYTHON
elif command -v python >/dev/null 2>&1; then PY=python
else PY=python3
fi

minutes=6
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  case "${args[i]}" in
    --minutes) minutes=${args[i + 1]:-6} ;;
    --minutes=*) minutes=${args[i]#--minutes=} ;;
  esac
done
# A last resort only: the Python side cuts every step at its slice of the budget.
hard_limit=$(awk -v m="$minutes" 'BEGIN { s = int(m * 60 + 30); print (s > 30 ? s : 30) }' 2>/dev/null || echo 390)

timeout --kill-after=5 "$hard_limit" "$PY" scripts/gpu_check.py "$@"
rc=$?
if [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then
  echo "{\"gpu_check\": 1, \"ok\": false, \"error\": \"killed after ${hard_limit} s (budget ${minutes} min)\"}"
fi
exit "$rc"
