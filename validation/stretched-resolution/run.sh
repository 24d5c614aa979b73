#!/usr/bin/env bash
# Yeoh disc (c = 2e-5), planar extension: both folds (Ca_c, compact branch turns; Ca_s,
# stretched branch turns) on 20, 21, 28 and 40 rings, same continuation options on every mesh.
# kappa l_min = 2.1842 is the default: the regularization blob shrinks with the mesh.
# From the repository root:  bash validation/stretched-resolution/run.sh [RINGS ...]
# (LAMINA=path/to/lamina for a built binary; WORK=folder for the full run folders.)
# One lamina process at a time, 1 thread (shared 2-core machine).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/stretched-resolution}
R=validation/stretched-resolution/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
RINGS=${*:-20 21 28 40}
for n in $RINGS; do
  d=r$n
  { date -u +%FT%TZ; uptime; nproc; } > "$W/$d.uptime"
  $B mesh --resolution "$n" --json > "$W/$d.mesh.txt" 2>&1 || true
  $T $B continue --param ca --from 0.25 --to 0.35 --ds 0.02 --ds-max 0.3 --max-points 80 --eigs 0 \
    --set c=2e-5 --set sheet.resolution="$n" --threads 1 --force --out "$W/$d" > "$W/$d.txt" 2> "$W/$d.log"
  mkdir -p "$R/$d"
  cp "$W/$d/branch.csv" "$W/$d/manifest.json" "$W/$d.txt" "$W/$d.log" "$W/$d.uptime" "$W/$d.mesh.txt" "$R/$d/"
done
python3 validation/stretched-resolution/postprocess.py
