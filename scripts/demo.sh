#!/usr/bin/env bash
# Set up .venv, then run the main job end to end on a generated corpus: synthesise a raw corpus, ingest it
# into shards, take the predefined split, train and score Mix-StAGE (cpu preset, a short schedule) beside
# its controls (the mean poses, a random training window, the model on shuffled audio, and the
# audio-determined oracle from the corpus' truth), and render videos and plots of the run. 400 steps is a
# smoke-sized schedule: see benchmarks/RESULTS.md for the grids at 800 steps and 3 seeds.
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
"$PATS" validate "$OUT/corpus"
"$PATS" bench --model mixstage --corpus "$OUT/corpus" --speakers corden,lec_cosmic,ytch_prof,oliver \
  --preset cpu --steps 400 --lr 1e-3 --select pck --truth "$OUT/raw/truth/truth.h5" --out "$OUT/bench"
"$PATS" render "$OUT/bench" --windows 2 --audio "$OUT/raw"
echo
echo "corpus:   $OUT/corpus (manifest.csv, rejects.csv, shards/); raw corpus: $OUT/raw"
echo "tables:   $OUT/bench/table.md (also results.json, results.csv)"
echo "pictures: $OUT/bench/render/report.html (open it in a browser: the tables, window*.mp4 videos, transfer_grid.png,"
echo "          tsne.png, dev_curves.png)"
