#!/usr/bin/env bash
# Cusps of the fold curves (issue 25 item 3): where the two folds of the steady branch l(Ca) meet
# and bistability ends, computed by `lamina continue --fold-curve` (lamina::solve::fold_curve)
# instead of extrapolated from fold pairs. Each case: a continuation in Ca at a c with two folds
# finds the first fold, whose fold curve is followed in c through the cusp and back along the
# other fold. Paper meshes, K_B = 1e-3, regularized Stokeslet, direct sum, as in the fold-pair
# runs it is compared with (../yeoh-phase-diagram, ../square-bistability, ../biaxial-bistability).
# From the repository root:  bash validation/fold-curves/run.sh   (CASES="disc square" for a subset;
# the cases: disc, disc-ds2-0.15, square, biaxial-disc, biaxial-rect)
# (the committed disc-ds2-0.15 and square results were stopped by SIGTERM once past their cusp and
# back at the fold pairs' c; see README.md)
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/fold-curves}
R=validation/fold-curves/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
# name|arguments
cases=(
  "disc|--from 0.3 --to 0.45 --ds 0.02 --ds-max 0.3 --set c=5e-5 --to2 1e-4 --set sheet.resolution=20"
  "disc-ds2-0.15|--from 0.3 --to 0.45 --ds 0.02 --ds-max 0.3 --set c=5e-5 --to2 1e-4 --set sheet.resolution=20 --ds2 0.15 --ds2-max 0.3"
  "square|--from 0.19 --to 0.25 --ds 0.02 --ds-max 0.3 --set c=1e-4 --to2 4e-4 --set sheet.shape=square --set sheet.resolution=32 --set init.rotate=[0,0,45] --ds2 0.15 --ds2-max 0.3"
  # biaxial extension (../biaxial-bistability): the rotation about z is neutral, so these carry
  # the rotation phase condition of the continuation (its section moved to each base point)
  "biaxial-disc|--from 0.37 --to 0.45 --ds 0.02 --ds-max 0.3 --set c=4e-4 --to2 6e-4 --set flow.kind=biaxial --set sheet.resolution=20 --ds2 0.15 --ds2-max 0.3"
  "biaxial-rect|--from 0.38 --to 0.405 --ds 0.02 --ds-max 0.3 --set c=1.5e-5 --to2 2e-5 --set flow.kind=biaxial --set sheet.shape=rectangle --set sheet.resolution=16 --ds2 0.15 --ds2-max 0.3"
)
for cs in "${cases[@]}"; do
  name=${cs%%|*}; args=${cs#*|}
  if [ -n "${CASES:-}" ] && [[ " $CASES " != *" $name "* ]]; then continue; fi
  # shellcheck disable=SC2086
  $T $B continue --fold-curve --param ca --param2 c --eigs 0 --max-points 80 --threads 1 --force $args \
    --out "$W/$name" > "$W/$name.txt" 2> "$W/$name.log" || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/fold_curve.csv" "$W/$name/fold_curve.svg" "$W/$name/manifest.json" "$W/$name.log" "$W/$name.txt" "$R/$name/" || true
done
