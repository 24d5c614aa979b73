#!/usr/bin/env bash
# Paper Fig. 6: stretched steady states, Yeoh c = 5e-5, planar extension, K_B = 1e-3, at Ca just
# above each shape's neo-Hookean Ca_c: disc 0.35, square 0.22, rectangle 0.24, paper meshes
# (given explicitly: the built-in scene's resolution is 10). Perturbed starts (init.noise = 0.05
# l_min, seeded), so that neither flatness nor mirror symmetry is imposed by the start; the square
# starts with a diagonal along x. Each case: time-stepped from rest (bs32) to steady, then
# polished by Newton with its 4 rightmost eigenvalues (`lamina steady --eigs 4`, init.from).
# From the repository root:  bash validation/stretched-shapes/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/stretched-shapes}
R=validation/stretched-shapes/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
cases=(
  "disc|--set ca=0.35 --set sheet.resolution=20"
  "square|--set ca=0.22 --set sheet.shape=square --set sheet.resolution=32 --set init.rotate=[0,0,45]"
  "rectangle|--set ca=0.24 --set sheet.shape=rectangle --set sheet.resolution=16"
)
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  # (SKIP_RUN=1: only the Newton polish, from the existing time-stepped runs)
  if [ -z "${SKIP_RUN:-}" ]; then
    # shellcheck disable=SC2086
    $T $B run $args --set c=5e-5 --set init.noise=0.05 --set stop.t_max=200 --set output.every=1 \
      --set output.frames_every=10 --threads 1 --force --out "$W/run_$name" > "$W/run_$name.txt" 2>&1
  fi
  # shellcheck disable=SC2086
  $T $B steady $args --set c=5e-5 --set init.from="$W/run_$name" --eigs 4 --threads 1 --force \
    --out "$W/steady_$name" > "$W/steady_$name.txt" 2>&1
  mkdir -p "$R/$name"
  cp "$W/run_$name/observables.csv" "$W/run_$name/manifest.json" "$W/run_$name.txt" "$R/$name/"
  cp "$W/steady_$name/manifest.json" "$R/$name/steady_manifest.json"
  cp "$W/steady_$name.txt" "$W/steady_$name/newton.csv" "$R/$name/"
  if [ -f "$W/steady_$name/eigenvalues.csv" ]; then cp "$W/steady_$name/eigenvalues.csv" "$R/$name/"; fi
  cp "$(ls "$W/steady_$name"/frames/*.vtp | tail -1)" "$R/$name/final.vtp"
done
python3 validation/stretched-shapes/postprocess.py
