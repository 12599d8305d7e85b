#!/usr/bin/env bash
# Set up .venv, then run the main job end to end on a generated corpus:
# synthesise a raw corpus, ingest it into shards, take the predefined split, and print a summary.
# Usage: scripts/demo.sh [OUT_DIR]   (default demo/)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh .venv
OUT=${1:-demo}
PATS=.venv/bin/pats
"$PATS" synth "$OUT/raw" --speakers 4 --minutes 10 --seed 0 --force
"$PATS" ingest "$OUT/raw" "$OUT/corpus"
"$PATS" split "$OUT/corpus" --by predefined
"$PATS" info "$OUT/corpus"
echo "corpus: $OUT/corpus (manifest.csv, rejects.csv, shards/); raw corpus: $OUT/raw"
