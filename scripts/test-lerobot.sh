#!/usr/bin/env bash
# Read psg's LeRobot export with LeRobot itself: install lerobot into an environment of its own
# (.venv-lerobot, never .venv: lerobot pins an older torch and pulls diffusers, opencv, wandb ...)
# and run tests/test_dataset_lerobot.py there. Re-running reuses the environment.
#
#   bash scripts/test-lerobot.sh [PYTEST ARGS...]
#
# Environment (all optional):
#   PYTHON          interpreter the environment is made from (default python3; lerobot 0.4.x needs
#                   >= 3.10, lerobot >= 0.5 needs >= 3.12)
#   LEROBOT         the pip requirement for lerobot (default: the version this project was tested with)
#   TORCH_INDEX     an extra wheel index for torch and torchvision, e.g. PyTorch's CPU-only index (the
#                   "CPU" choice of PyTorch's install selector): it skips the ~3 GB of CUDA libraries
#                   that the default torch wheel depends on
#   LEROBOT_VENV    where the environment goes (default .venv-lerobot, git-ignored)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
LEROBOT=${LEROBOT:-lerobot==0.4.4}
VENV=${LEROBOT_VENV:-.venv-lerobot}
say() { echo "psg test-lerobot: $*" >&2; }

if [ ! -x "$VENV/bin/python" ]; then
    say "creating $VENV with $("$PY" --version 2>&1)"
    "$PY" -m venv "$VENV"
fi
VPY="$VENV/bin/python"
"$VPY" -m pip install --quiet --upgrade pip

# lerobot caps torch (0.4.4: torch<2.11), so torch is resolved together with lerobot, not taken
# from psg's own .venv. A CPU-only index joins that resolution: its builds (2.10.0+cpu) rank above
# the same version without a local label, so pip takes them within lerobot's cap.
EXTRA=()
[ -z "${TORCH_INDEX:-}" ] || EXTRA=(--extra-index-url "$TORCH_INDEX")

# psg itself: the native module already built for this interpreter (by scripts/setup.sh's editable
# install, which leaves it in python/psg/) is used in place; otherwise pip builds it (maturin, cargo).
SUFFIX=$("$VPY" -c "import sysconfig; print(sysconfig.get_config_var('EXT_SUFFIX'))")
DEPS=$(mktemp)
trap 'rm -f "$DEPS"' EXIT
if [ -e "python/psg/_psg_io$SUFFIX" ] && "$VPY" -c "import tomllib" 2>/dev/null; then
    say "using the native module python/psg/_psg_io$SUFFIX in place (PYTHONPATH=python)"
    # psg's runtime dependencies, read from pyproject.toml so that they are listed once.
    "$VPY" -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" >"$DEPS"
    export PYTHONPATH="$PWD/python${PYTHONPATH:+:$PYTHONPATH}"
else
    say "no native module for this interpreter in python/psg/: pip builds psg (Rust, several minutes)"
    echo "-e ." >"$DEPS"
fi

say "installing $LEROBOT, psg's dependencies and pytest into $VENV (the first time downloads ~4 GB)"
"$VPY" -m pip install --progress-bar off "${EXTRA[@]}" "$LEROBOT" pytest pytest-timeout -r "$DEPS" |
    grep --line-buffered -E "^(Collecting|Downloading|Building|Successfully|Installing|ERROR)" || true
"$VPY" -c "import lerobot.datasets.lerobot_dataset, psg.dataset" || {
    say "the install failed: see pip's output above"
    exit 1
}
say "lerobot $("$VPY" -c "from importlib.metadata import version; print(version('lerobot'))"), torch $("$VPY" -c "import torch; print(torch.__version__)")"
exec "$VPY" -m pytest -ra tests/test_dataset_lerobot.py "$@"
