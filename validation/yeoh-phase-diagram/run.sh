#!/usr/bin/env bash
# Phase diagram Ca_c(c), Ca_s(c) of the Yeoh disc in planar extension (paper fig:resp_disc_all b):
# the folds of the steady branch (`lamina continue --param ca`, no eigenvalues), K_B = 1e-3, paper
# mesh (20 rings, 841 nodes), direct sum, for c = 1e-5, 3e-5, 5e-5, 7e-5 (c = 2e-5 and 1e-4 are
# ../yeoh-s-curve/results, reused; the same continuation settings).
# From the repository root:  bash validation/yeoh-phase-diagram/run.sh   (CS="1e-5 3e-5" for a subset)
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/yeoh-phase-diagram}
R=validation/yeoh-phase-diagram/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--set sheet.resolution=20 --threads 1 --force"
for c in ${CS:-1e-5 3e-5 5e-5 7e-5}; do
  $T $B continue --param ca --from 0.2 --to 0.45 --ds 0.02 --ds-max 0.3 --max-points 80 --eigs 0 \
    --set c=$c $S --out "$W/c$c" > "$W/c$c.txt" 2> "$W/c$c.log" || echo "c$c failed" >&2
  mkdir -p "$R/c$c"
  cp "$W/c$c/branch.csv" "$W/c$c/branch.svg" "$W/c$c/manifest.json" "$W/c$c.log" "$R/c$c/" || true
done
python3 validation/yeoh-phase-diagram/postprocess.py
