#!/usr/bin/env bash
# Fig. 9 stability check at Ca = 0.21 (inside lamina's bistable window 0.2050-0.2156, c = 1e-4):
# two Newton steady states (`lamina steady`, pseudo-transient Newton, which follows the dynamics
# into a basin) with the 4 rightmost eigenvalues of the full Jacobian (in- and out-of-plane),
# each from a perturbed start (init.noise = 1e-3 l_min, seeded), so neither flatness nor mirror
# symmetry is imposed by the start:
#   compact:   from the rest state (diagonal on x);
#   stretched: from the last point of the c = 1e-4 branch (Ca = 0.333, l = 20.73; its checkpoint
#              is already turned, so no init.rotate here).
# Needs run.sh's runs/square-bistability/c1e-4. From the repository root:
#   bash validation/square-bistability/stability.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/square-bistability}
R=validation/square-bistability/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--set sheet.shape=square --set sheet.resolution=32 --set c=1e-4 --set ca=0.21 --set init.noise=1e-3 --eigs 4 --threads 1 --force"
# shellcheck disable=SC2086
$T $B steady $S --set init.rotate=[0,0,45] --out "$W/steady_compact" > "$W/steady_compact.txt" 2>&1 || echo "compact failed" >&2
# shellcheck disable=SC2086
$T $B steady $S --set init.from="$W/c1e-4" --out "$W/steady_stretched" > "$W/steady_stretched.txt" 2>&1 || echo "stretched failed" >&2
for k in compact stretched; do
  mkdir -p "$R/steady_$k"
  cp "$W/steady_$k.txt" "$W/steady_$k/manifest.json" "$R/steady_$k/" || true
  for f in newton.csv eigenvalues.csv observables.csv; do
    if [ -f "$W/steady_$k/$f" ]; then cp "$W/steady_$k/$f" "$R/steady_$k/"; fi
  done
done
