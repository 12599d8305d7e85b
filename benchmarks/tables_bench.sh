#!/usr/bin/env bash
# The evidence run of issue 6: the paper's Table 1 and Table 2 grids at the cpu preset on a generated
# 4-speaker corpus (2 h of intervals). The runs are trained two at a time (one torch thread each, which
# uses 2 cores better than one run on 2 threads), into the folders `pats bench --suite` uses; the two
# suite commands at the end then find every run finished, score them all with one classifier per speaker
# set and write the tables. Copies the tables and results into benchmarks/results/tables/.
# Usage: benchmarks/tables_bench.sh [OUT] [STEPS]   (default /tmp/pats_tables, 3000)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/pats_tables}
STEPS=${2:-3000}
PATS=.venv/bin/pats
[ -f "$OUT/corpus/manifest.csv" ] || {
  "$PATS" synth "$OUT/raw" --speakers 4 --minutes 120 --seed 0 --force
  "$PATS" ingest "$OUT/raw" "$OUT/corpus"
  "$PATS" split "$OUT/corpus" --by predefined
}
TRAIN=(--corpus "$OUT/corpus" --preset cpu --steps "$STEPS" --lr 1e-3 --select pck --eval-every 200 --seeds 0)
S2=corden,lec_cosmic
S4=corden,lec_cosmic,ytch_prof,oliver
ARM="lec_cosmic|leftarm,lec_cosmic|rightarm"
{
  for m in mixstage stage munit; do echo "spk2 $m $S2"; echo "spk4 $m $S4"; echo "primary_arm $m $ARM"; done
  for m in s2g cmixgan; do echo "spk2 $m $S2"; done
  for m in s2g cmixgan; do echo "spk4 $m $S4"; done
} | OMP_NUM_THREADS=1 xargs -P 2 -L 1 sh -c \
  "\"$PATS\" bench --model \"\$1\" --speakers \"\$2\" --out \"$OUT/runs/\$0/\$1\" ${TRAIN[*]} > \"$OUT/train_\$0_\$1.log\" 2>&1"
for suite in table1 table2; do
  "$PATS" bench --suite "$suite" "${TRAIN[@]}" --out "$OUT/runs"
done
DEST=benchmarks/results/tables
mkdir -p "$DEST"
cp "$OUT/runs/table1.md" "$OUT/runs/table2.md" "$DEST/"
for f in "$OUT"/runs/*/*/results.json; do
  rel=${f#"$OUT/runs/"}; mkdir -p "$DEST/$(dirname "$rel")"; cp "$f" "$DEST/$rel"
done
