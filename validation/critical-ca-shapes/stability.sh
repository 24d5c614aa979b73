#!/usr/bin/env bash
# Stability along the planar branches, on coarse meshes (eigenvalues at every point are too slow
# on the paper meshes on the 2-core VM): the 3 rightmost eigenvalues per point (--eigs 3) for
#  - the square with a diagonal along x (16 cells, 289 nodes),
#  - the square with its sides along x and y (16 cells): the symmetric state the solver also
#    reaches from a sides-aligned start (the paper: not the stable orientation),
#  - the rectangle with its long edge along x (8 cells on the short edge, 153 nodes).
# From the repository root:  bash validation/critical-ca-shapes/stability.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/critical-ca-shapes}
R=validation/critical-ca-shapes/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--threads 1 --force --eigs 3 --ds 0.02 --ds-max 0.3 --max-points 13"
cases=(
  "square16_diag_planar_eigs|--from 0.1 --to 0.3 --set sheet.shape=square --set sheet.resolution=16 --set init.rotate=[0,0,45]"
  "square16_sides_planar_eigs|--from 0.1 --to 0.3 --set sheet.shape=square --set sheet.resolution=16"
  "rectangle8_planar_eigs|--from 0.1 --to 0.3 --set sheet.shape=rectangle --set sheet.resolution=8"
)
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then continue; fi
  # shellcheck disable=SC2086
  $T $B continue --param ca $args $S --out "$W/$name" > "$W/$name.txt" 2> "$W/$name.log" || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/branch.csv" "$W/$name/branch.svg" "$W/$name/manifest.json" "$W/$name.log" "$R/$name/" || true
done
