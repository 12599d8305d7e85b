#!/usr/bin/env bash
# Set up .venv (CPU torch, the package, pytest) and run the test suite.
# Usage: scripts/test.sh [pytest arguments]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh .venv
exec .venv/bin/python -m pytest "$@"
