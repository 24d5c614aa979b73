#!/usr/bin/env bash
# Stability on the paper meshes near the folds (the coarse-mesh branches of stability.sh show
# out-of-plane unstable modes on the compact branch of the 8-cell rectangle and the 16-cell
# sides-aligned square): the rectangle's planar branch with 3 eigenvalues at every point, and the
# 3 rightmost eigenvalues of Newton states (from rest) close below each other fold.
# From the repository root:  bash validation/critical-ca-shapes/stability_paper_mesh.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/critical-ca-shapes}
R=validation/critical-ca-shapes/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" rectangle16_planar_eigs "* ]]; then
  name=rectangle16_planar_eigs
  $T $B continue --param ca --from 0.1 --to 0.3 --set sheet.shape=rectangle --set sheet.resolution=16 \
    --threads 1 --force --eigs 3 --ds 0.02 --ds-max 0.3 --max-points 11 --out "$W/$name" > "$W/$name.txt" 2> "$W/$name.log" || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/branch.csv" "$W/$name/branch.svg" "$W/$name/manifest.json" "$W/$name.log" "$R/$name/" || true
fi
cases=(
  "eigs_square32_diag_planar_ca0.21|--set ca=0.21 --set sheet.shape=square --set sheet.resolution=32 --set init.rotate=[0,0,45]"
  "eigs_disc20_biaxial_ca0.385|--set ca=0.385 --set flow.kind=biaxial --set sheet.resolution=20"
  "eigs_square32_biaxial_ca0.305|--set ca=0.305 --set flow.kind=biaxial --set sheet.shape=square --set sheet.resolution=32"
  "eigs_rectangle16_biaxial_ca0.39|--set ca=0.39 --set flow.kind=biaxial --set sheet.shape=rectangle --set sheet.resolution=16"
)
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then continue; fi
  # shellcheck disable=SC2086
  $T $B steady $args --eigs 3 --threads 1 --force --out "$W/$name" > "$W/$name.txt" 2>&1 || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/manifest.json" "$W/$name/eigenvalues.csv" "$W/$name.txt" "$R/$name/" || true
done
