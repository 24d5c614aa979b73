#!/usr/bin/env bash
# The GNU parallel recipe of README.md ("Sweeps"), run once on a tiny sweep:
# a 6-ring disc, adaptive stepper, Ca = 0.10, 0.20, 0.30, one case per GNU parallel job,
# two jobs at a time, one thread each; then the same command again (every case is skipped),
# and `lamina collect`. Run folders go to runs/ (not committed); results/ gets the listing,
# GNU parallel's job log, the table, the plot and each case's manifest.
# From the repository root after `cargo build --release`:  validation/sweep-demo/run.sh
set -euo pipefail
cd "$(dirname "$0")"
LAMINA=${LAMINA:-../../target/release/lamina}
rm -rf runs results && mkdir -p runs results
ARGS=(--set sheet.resolution=6 --set time.method=bs32 --set stop.t_max=30 --set output.frames_every=0
      --grid ca=0.10:0.30:0.10 --out runs/sweep)
"$LAMINA" sweep "${ARGS[@]}" --list | tee results/list.txt
N=$(grep -vc '^#' results/list.txt)
seq 0 $((N - 1)) | parallel -j 2 --joblog results/parallel.joblog \
    "$LAMINA" sweep "${ARGS[@]}" --case {} --threads 1 --quiet
echo "--- again: finished cases are skipped"
seq 0 $((N - 1)) | parallel -j 2 "$LAMINA" sweep "${ARGS[@]}" --case {} --threads 1 --quiet
"$LAMINA" collect runs/sweep --out results/table.csv
for d in runs/sweep/ca=*; do cp "$d/manifest.json" "results/manifest_$(basename "$d").json"; done
cp runs/sweep/sweep.json results/
