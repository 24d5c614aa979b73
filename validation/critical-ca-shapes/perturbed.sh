#!/usr/bin/env bash
# Time-stepped check of the out-of-plane instability of the flat planar rectangle (paper mesh,
# 16 cells) found by the eigenvalues of stability_paper_mesh.sh: Ca = 0.215 (between the
# eigenvalue crossing, ~0.20, and the flat branch's fold, 0.2283) and Ca = 0.19 (below the
# crossing), from rest with a random displacement of every node up to 0.01 l_min (init.noise)
# so that out-of-plane modes are seeded; bs32, until steady or t = 40. Then the flat state at
# Ca = 0.215 on a finer rectangle (24 cells) with its eigenvalues.
# From the repository root:  bash validation/critical-ca-shapes/perturbed.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/critical-ca-shapes}
R=validation/critical-ca-shapes/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
for ca in ${CAS:-0.215 0.19}; do
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" run_ca$ca "* ]]; then continue; fi
  name=run_rectangle16_planar_noise_ca$ca
  $T $B run --set ca=$ca --set sheet.shape=rectangle --set sheet.resolution=16 --set init.noise=0.01 \
    --set stop.t_max=40 --set output.every=0.05 --set output.frames_every=1 \
    --threads 1 --force --out "$W/$name" > "$W/$name.txt" 2>&1 || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/manifest.json" "$W/$name.txt" "$R/$name/" || true
  python3 -c "import sys; sys.path.insert(0, 'validation/common'); from post import thin_copy; thin_copy('$W/$name', '$R/$name/observables.csv')" || true
done
# one refinement of the rectangle (24 cells on the short edge, 1225 nodes): the flat state at
# Ca = 0.215 by Newton from rest, and its 3 rightmost eigenvalues
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" eigs_rectangle24_planar_ca0.215 "* ]]; then
  name=eigs_rectangle24_planar_ca0.215
  $T $B steady --set ca=0.215 --set sheet.shape=rectangle --set sheet.resolution=24 --eigs 3 \
    --threads 1 --force --out "$W/$name" > "$W/$name.txt" 2>&1 || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/manifest.json" "$W/$name/eigenvalues.csv" "$W/$name.txt" "$R/$name/" || true
fi
