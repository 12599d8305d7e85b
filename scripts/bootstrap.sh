#!/usr/bin/env bash
# Make a virtual environment with the CPU build of torch and this package installed.
# Usage: scripts/bootstrap.sh [VENV_DIR]   (default .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${1:-.venv}
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check)
if ! "$VENV/bin/python" -c "import torch" 2>/dev/null; then
  # A wheel already on this machine (pip's find-links) wins; otherwise the CPU build from PyTorch's index,
  # so that a plain `torch` requirement does not pull a multi-GB CUDA build.
  "${PIP[@]}" install -q --no-index --no-deps torch==2.13.0 2>/dev/null \
    || "${PIP[@]}" install -q torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
fi
"${PIP[@]}" install -q -e ".[test,dask]"
