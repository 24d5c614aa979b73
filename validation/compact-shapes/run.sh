#!/usr/bin/env bash
# Stable compact steady states (paper Fig. 4: planar extension, Ca = 0.1; Fig. 11: biaxial
# extension, Ca = 0.2) of the disc, square and rectangle: neo-Hookean, K_B = 1e-3, the paper's
# meshes (given explicitly: the built-in scene's resolution is 10 for every shape), direct sum.
# Newton-Krylov (`lamina steady`) from the flat rest shape; planar square with a diagonal along x
# (init.rotate=[0,0,45], its stable orientation, ../square-orientation), planar rectangle long
# edge along x; plus one time-stepped cross-check (`lamina run`, rectangle, planar, Ca = 0.1) and
# the 3 rightmost eigenvalues of the two planar non-disc states (stability in the full space).
# From the repository root:  bash validation/compact-shapes/run.sh
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/compact-shapes}
R=validation/compact-shapes/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--threads 1 --force"
cases=(
  "disc_planar|--set ca=0.1 --set sheet.resolution=20"
  "square_planar|--set ca=0.1 --set sheet.shape=square --set sheet.resolution=32 --set init.rotate=[0,0,45]"
  "rectangle_planar|--set ca=0.1 --set sheet.shape=rectangle --set sheet.resolution=16"
  "disc_biaxial|--set ca=0.2 --set flow.kind=biaxial --set sheet.resolution=20"
  "square_biaxial|--set ca=0.2 --set flow.kind=biaxial --set sheet.shape=square --set sheet.resolution=32"
  "rectangle_biaxial|--set ca=0.2 --set flow.kind=biaxial --set sheet.shape=rectangle --set sheet.resolution=16"
)
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then continue; fi
  # shellcheck disable=SC2086
  $T $B steady $args $S --out "$W/$name" > "$W/$name.txt" 2>&1 || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/manifest.json" "$W/$name/newton.csv" "$W/$name/observables.csv" "$W/$name.txt" "$R/$name/" || true
done
# stability of the planar square (diagonal on x) and rectangle: 3 rightmost eigenvalues
for name in square_planar rectangle_planar; do
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" eigs_$name "* ]]; then continue; fi
  c=$(printf '%s\n' "${cases[@]}" | grep "^$name|"); args=${c#*|}
  # init.rotate is applied on top of init.from's state: drop it here (the state is already turned)
  args=${args//--set init.rotate=\[0,0,45\]/}
  # shellcheck disable=SC2086
  $T $B steady $args --set init.from="$W/$name" --eigs 3 $S --out "$W/eigs_$name" > "$W/eigs_$name.txt" 2>&1 || echo "eigs_$name failed" >&2
  mkdir -p "$R/eigs_$name"
  cp "$W/eigs_$name/manifest.json" "$W/eigs_$name/eigenvalues.csv" "$W/eigs_$name.txt" "$R/eigs_$name/" || true
done
# time-stepped cross-check: rectangle, planar, Ca = 0.1, from rest (bs32, the default stepper)
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" run_rectangle_planar "* ]]; then
  $T $B run --set ca=0.1 --set sheet.shape=rectangle --set sheet.resolution=16 --set stop.t_max=40 \
    --set output.frames_every=0 $S --out "$W/run_rectangle_planar" > "$W/run_rectangle_planar.txt" 2>&1 || echo "run failed" >&2
  mkdir -p "$R/run_rectangle_planar"
  cp "$W/run_rectangle_planar/manifest.json" "$W/run_rectangle_planar.txt" "$R/run_rectangle_planar/" || true
fi
WORK="$W" python3 validation/compact-shapes/postprocess.py
