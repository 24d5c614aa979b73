#!/usr/bin/env bash
# Paper Fig. 10 (rectangle, Yeoh c = 7e-5, planar extension, K_B = 1e-3, paper mesh: 16 cells on
# the short edge, 561 nodes, long edge along x):
#  1. the steady branch from Ca = 0.2 by continuation, with the 2 rightmost in-plane eigenvalues
#     per point (--eigs-in-plane: the branch from the flat rest state is flat, so in- and
#     out-of-plane modes decouple; the out-of-plane ones crowd the rightmost eigenvalues, see
#     README), the mirror-breaking branch point located and the tilted branch followed;
#  2. the out-of-plane stability of the flat compact state at Ca = 0.19 and 0.2054 by time
#     stepping from the Newton state with a seeded perturbation (init.noise = 1e-4 l_min);
#  3. the transient of Fig. 10a: from rest (perturbed, init.noise = 0.01 l_min) at Ca = 0.24.
# From the repository root:  bash validation/rectangle-pitchfork/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/rectangle-pitchfork}
R=validation/rectangle-pitchfork/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--set sheet.shape=rectangle --set sheet.resolution=16 --set c=7e-5 --threads 1 --force"
if [ -z "${SKIP_BRANCH:-}" ]; then
  # shellcheck disable=SC2086
  $T $B continue --param ca --from 0.2 --to 0.3 --ds 0.05 --ds-max 0.3 --max-points 40 --eigs 2 \
    --eigs-in-plane $S --out "$W/branch" > "$W/branch.txt" 2> "$W/branch.log"
  mkdir -p "$R/branch"
  cp "$W/branch/branch.csv" "$W/branch/branch.svg" "$W/branch/manifest.json" "$W/branch.txt" "$W/branch.log" "$R/branch/"
fi
for ca in 0.19 0.2054; do
  # shellcheck disable=SC2086
  $B steady $S --set ca=$ca --out "$W/steady_$ca" > "$W/steady_$ca.txt" 2>&1
  # shellcheck disable=SC2086
  $T $B run $S --set ca=$ca --set init.from="$W/steady_$ca" --set init.noise=1e-4 --set stop.t_max=12 \
    --set stop.steady_tol=1e-12 --set output.every=1 --out "$W/oop_$ca" > "$W/oop_$ca.txt" 2>&1
  mkdir -p "$R/oop_$ca"
  cp "$W/oop_$ca/observables.csv" "$W/oop_$ca/manifest.json" "$W/oop_$ca.txt" "$R/oop_$ca/"
done
# shellcheck disable=SC2086
$T $B run $S --set ca=0.24 --set init.noise=0.01 --set stop.t_max=150 --set output.every=0.5 \
  --set output.frames_every=20 --out "$W/transient" > "$W/transient.txt" 2>&1
mkdir -p "$R/transient"
cp "$W/transient/observables.csv" "$W/transient/manifest.json" "$W/transient.txt" "$R/transient/"
# 3b. the steady criterion stopped it at t = 50 while mirror_y was still growing: continue from its
# last state (time restarts at 0) with the steady stop off
# shellcheck disable=SC2086
$T $B run $S --set ca=0.24 --set init.from="$W/transient" --set stop.t_max=100 --set stop.steady_tol=1e-12 \
  --set output.every=0.5 --set output.frames_every=20 --out "$W/transient2" > "$W/transient2.txt" 2>&1
mkdir -p "$R/transient2"
cp "$W/transient2/observables.csv" "$W/transient2/manifest.json" "$W/transient2.txt" "$R/transient2/"
# 3c. the same transient in one run with the growth-aware steady test (no stop on the plateau)
# shellcheck disable=SC2086
$T $B run $S --set ca=0.24 --set init.noise=0.01 --set time.method=imex --set stop.t_max=150 \
  --set output.every=0.5 --set output.frames_every=20 --out "$W/transient_imex" > "$W/transient_imex.txt" 2>&1
mkdir -p "$R/transient_imex"
cp "$W/transient_imex/observables.csv" "$W/transient_imex/manifest.json" "$W/transient_imex.txt" "$R/transient_imex/"
python3 validation/rectangle-pitchfork/postprocess.py
