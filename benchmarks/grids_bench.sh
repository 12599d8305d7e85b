#!/usr/bin/env bash
# The paper's Table 1 and Table 2 grids on the calibrated generated corpus: the 10 speakers the grids name (the
# 2-, 4- and 8-speaker sets and every attribute pair of Table 2), 3 seeds, every control, the cpu preset.
# Two processes, one per core (one torch thread each): Table 1's single-speaker models (S2G, CMix-GAN) in one,
# Table 2 (MUNIT, StAGE, Mix-StAGE on every set and pair, which Table 1 shares) in the other; then both suite
# commands find every run finished and write the tables. `pats bench` resumes: rerun this to continue.
# The findings claim by claim: python benchmarks/grid_claims.py OUT/runs.
# Usage: benchmarks/grids_bench.sh [OUT] [STEPS]   (default /tmp/pats_grids, 800)
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/pats_grids}
STEPS=${2:-800}
PATS=.venv/bin/pats
export OMP_NUM_THREADS=1
[ -f "$OUT/corpus/manifest.csv" ] || {
  "$PATS" synth "$OUT/raw" --styles corden,lec_cosmic,ytch_prof,oliver,ellen,noah,lec_evol,maher,seth,chemistry \
    --minutes 160 --seed 0 --force &&
    "$PATS" ingest "$OUT/raw" "$OUT/corpus" --jobs 2 &&
    "$PATS" split "$OUT/corpus" --by predefined
} || exit 1
COMMON=(--corpus "$OUT/corpus" --preset cpu --steps "$STEPS" --eval-every 50 --lr 1e-3 --select pck --seeds 0,1,2
  --truth "$OUT/raw/truth/truth.h5" --out "$OUT/runs")
date
("$PATS" bench --suite table1 --models s2g,cmixgan "${COMMON[@]}" > "$OUT/table1_single.log" 2>&1) &
("$PATS" bench --suite table2 "${COMMON[@]}" > "$OUT/table2.log" 2>&1) &
wait
"$PATS" bench --suite table1 "${COMMON[@]}" > "$OUT/table1.log" 2>&1
"$PATS" bench --suite table2 "${COMMON[@]}" >> "$OUT/table2.log" 2>&1
date
