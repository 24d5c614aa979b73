#!/usr/bin/env bash
# Neo-Hookean (c = 0) critical capillary numbers Ca_c of the disc, square and rectangle as folds
# of the compact steady branch (`lamina continue --param ca`), planar and biaxial extension,
# K_B = 1e-3 (scene default), the paper's meshes (scene default resolutions: disc 20 rings, 841
# nodes; square 32 cells per edge, 1089 nodes; rectangle 16 cells on the short edge, 561 nodes;
# given explicitly: without a scene file the built-in scene sets sheet.resolution = 10 for every
# shape, so --set sheet.shape=square alone gives a 10-cell, 121-node square),
# regularized Stokeslet, direct sum, no eigenvalues on the branches (--eigs 0).
# Orientation: planar square with a diagonal along x (init.rotate=[0,0,45], the stable
# orientation, ../square-orientation); planar rectangle with its long edge along x (the mesh's
# default: the paper's "oriented with the extension direction"); biaxial: any (no preferred one).
# The disc in planar extension is ../newton/results/fold_disc20 (reused, not rerun here).
# From the repository root:  bash validation/critical-ca-shapes/run.sh
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/critical-ca-shapes}
R=validation/critical-ca-shapes/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--threads 1 --force --eigs 0 --ds 0.02 --ds-max 0.3 --max-points 13"
cases=(
  "square_planar|--from 0.1 --to 0.3 --set sheet.shape=square --set sheet.resolution=32 --set init.rotate=[0,0,45]"
  "rectangle_planar|--from 0.1 --to 0.3 --set sheet.shape=rectangle --set sheet.resolution=16"
  "disc_biaxial|--from 0.2 --to 0.5 --set sheet.resolution=20 --set flow.kind=biaxial"
  "square_biaxial|--from 0.2 --to 0.4 --set sheet.shape=square --set sheet.resolution=32 --set flow.kind=biaxial"
  "rectangle_biaxial|--from 0.2 --to 0.5 --set sheet.shape=rectangle --set sheet.resolution=16 --set flow.kind=biaxial"
  "disc_planar_low|--from 0.1 --to 0.36 --set sheet.resolution=20"
)
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then continue; fi
  # shellcheck disable=SC2086
  $T $B continue --param ca $args $S --out "$W/$name" > "$W/$name.txt" 2> "$W/$name.log" || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/branch.csv" "$W/$name/branch.svg" "$W/$name/manifest.json" "$W/$name.log" "$R/$name/" || true
done
python3 validation/critical-ca-shapes/postprocess.py
