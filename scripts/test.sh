#!/usr/bin/env bash
# Set up .venv (CPU torch, the package, pytest, ruff, mypy), check lint, format and types, run the test suite.
# Usage: scripts/test.sh [pytest arguments]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh .venv
.venv/bin/ruff check --quiet .
.venv/bin/ruff format --check --quiet .
.venv/bin/mypy --no-error-summary pats cli
exec .venv/bin/python -m pytest "$@"
