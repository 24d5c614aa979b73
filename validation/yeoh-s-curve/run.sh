#!/usr/bin/env bash
# The Yeoh disc's steady branch in planar extension, K_B = 1e-3, direct sum:
#  1. c = 2e-5 on the paper mesh (20 rings, 841 nodes) from Ca = 0.2 to 0.45 through both folds;
#  2. the three steady states at Ca = 0.33 by Newton (compact from rest; stretched from a
#     Ca = 0.40 state from rest), with their 3 rightmost eigenvalues;
#  3. c = 1e-4 on the paper mesh (monostable: no fold);
#  4. c = 2e-5 on 10 rings (221 nodes) with the 3 rightmost eigenvalues at every point (the
#     stability along each branch; at 20 rings one eigenvalue computation takes 3-6 minutes on
#     the development VM).
# From the repository root:  bash validation/yeoh-s-curve/run.sh
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/yeoh-s-curve}
R=validation/yeoh-s-curve/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--set sheet.resolution=20 --threads 1 --force"
$T $B continue --param ca --from 0.2 --to 0.45 --ds 0.02 --ds-max 0.3 --max-points 80 --eigs 0 \
  --set c=2e-5 $S --out "$W/c2e-5" > "$W/c2e-5.txt" 2> "$W/c2e-5.log"
$T $B steady --set c=2e-5 --set ca=0.33 $S --out "$W/steady_ca0.33_rest" > "$W/steady_ca0.33_rest.txt" 2>&1
$T $B steady --set c=2e-5 --set ca=0.40 $S --out "$W/steady_ca0.40_rest" > "$W/steady_ca0.40_rest.txt" 2>&1
$T $B steady --set c=2e-5 --set ca=0.33 --set init.from="$W/steady_ca0.40_rest" $S \
  --out "$W/steady_ca0.33_stretched" > "$W/steady_ca0.33_stretched.txt" 2>&1
# their eigenvalues (Newton restarts at the converged state: 0 steps)
$T $B steady --set c=2e-5 --set ca=0.33 --eigs 3 --set init.from="$W/steady_ca0.33_stretched" $S \
  --out "$W/eigs_ca0.33_stretched" > "$W/eigs_ca0.33_stretched.txt" 2>&1
$T $B steady --set c=2e-5 --set ca=0.33 --eigs 3 --set init.from="$W/steady_ca0.33_rest" $S \
  --out "$W/eigs_ca0.33_compact" > "$W/eigs_ca0.33_compact.txt" 2>&1
$T $B continue --param ca --from 0.2 --to 0.45 --ds 0.02 --ds-max 0.3 --max-points 80 --eigs 0 \
  --set c=1e-4 $S --out "$W/c1e-4" > "$W/c1e-4.txt" 2> "$W/c1e-4.log"
$T $B continue --param ca --from 0.2 --to 0.45 --ds 0.02 --ds-max 0.3 --max-points 80 --eigs 3 \
  --set c=2e-5 --set sheet.resolution=10 --threads 1 --force --out "$W/c2e-5_r10" > "$W/c2e-5_r10.txt" 2> "$W/c2e-5_r10.log"
# small outputs into the repository (the frames stay in $W)
for c in c2e-5 c1e-4 c2e-5_r10; do
  mkdir -p "$R/$c"
  cp "$W/$c/branch.csv" "$W/$c/branch.svg" "$W/$c/manifest.json" "$W/$c.txt" "$W/$c.log" "$R/$c/"
done
for s in steady_ca0.33_rest steady_ca0.40_rest steady_ca0.33_stretched eigs_ca0.33_compact eigs_ca0.33_stretched; do
  mkdir -p "$R/$s"
  cp "$W/$s/manifest.json" "$W/$s/newton.csv" "$W/$s.txt" "$R/$s/"
  if [ -f "$W/$s/eigenvalues.csv" ]; then cp "$W/$s/eigenvalues.csv" "$R/$s/"; fi
done
python3 validation/yeoh-s-curve/postprocess.py
