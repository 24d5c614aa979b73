#!/usr/bin/env bash
# Re-check of the eigenvalues published before the selection fix of 2026-12-16
# (`src/solve/eigs.rs::wanted_order`: shift-invert Arnoldi used to keep the Ritz values nearest the
# shift 0.05 and could drop an unstable one farther away). Recomputes, with the fixed selection
# and more eigenvalues (4 instead of 3):
#  1. ../newton's table: the neo-Hookean disc, paper mesh, Ca = 0.30, 0.32, 0.33, 0.335;
#  2. ../yeoh-s-curve's two stable states at Ca = 0.33 (c = 2e-5, paper mesh);
#  3. ../yeoh-s-curve's 10-ring c = 2e-5 branch with 3 eigenvalues per point.
# From the repository root:  bash validation/eig-recheck/run.sh   (LAMINA=binary, WORK=folder)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/eig-recheck}
R=validation/eig-recheck/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--set sheet.resolution=20 --threads 1 --force"
for ca in 0.30 0.32 0.33 0.335; do
  $T $B steady --set ca=$ca --eigs 4 $S --out "$W/nh_ca$ca" > "$W/nh_ca$ca.txt" 2>&1
  mkdir -p "$R/nh_ca$ca" && cp "$W/nh_ca$ca/eigenvalues.csv" "$W/nh_ca$ca/manifest.json" "$W/nh_ca$ca.txt" "$R/nh_ca$ca/"
done
$T $B steady --set c=2e-5 --set ca=0.33 --eigs 4 $S --out "$W/yeoh_compact" > "$W/yeoh_compact.txt" 2>&1
$T $B steady --set c=2e-5 --set ca=0.40 $S --out "$W/yeoh_ca0.40" > "$W/yeoh_ca0.40.txt" 2>&1
$T $B steady --set c=2e-5 --set ca=0.33 --eigs 4 --set init.from="$W/yeoh_ca0.40" $S \
  --out "$W/yeoh_stretched" > "$W/yeoh_stretched.txt" 2>&1
for d in yeoh_compact yeoh_stretched; do
  mkdir -p "$R/$d" && cp "$W/$d/eigenvalues.csv" "$W/$d/manifest.json" "$W/$d.txt" "$R/$d/"
done
$T $B continue --param ca --from 0.2 --to 0.45 --ds 0.02 --ds-max 0.3 --max-points 80 --eigs 3 \
  --set c=2e-5 --set sheet.resolution=10 --threads 1 --force --out "$W/c2e-5_r10" > "$W/c2e-5_r10.txt" 2> "$W/c2e-5_r10.log"
mkdir -p "$R/c2e-5_r10" && cp "$W/c2e-5_r10/branch.csv" "$W/c2e-5_r10/manifest.json" "$W/c2e-5_r10.txt" "$W/c2e-5_r10.log" "$R/c2e-5_r10/"
