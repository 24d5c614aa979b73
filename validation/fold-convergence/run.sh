#!/usr/bin/env bash
# Mesh convergence of the neo-Hookean disc's Ca_c fold (planar extension, K_B = 1e-3,
# kappa l_min = 2.1842, direct sum) at 10, 14, 20, 28 and 40 rings: `lamina continue` from
# Ca = 0.32 through the fold, no eigenvalues. From the repository root:
#   bash validation/fold-convergence/run.sh [RINGS...]
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/fold-convergence}
R=validation/fold-convergence/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
RINGS=${*:-10 14 20 28 40}
for r in $RINGS; do
  /usr/bin/time -f wall_s=%e,maxrss_kb=%M $B continue --param ca --from 0.32 --to 0.36 --ds 0.02 --max-points 16 --eigs 0 \
    --set sheet.resolution=$r --threads 1 --force --out "$W/r$r" > "$W/r$r.txt" 2> "$W/r$r.log"
  mkdir -p "$R/r$r"
  cp "$W/r$r/branch.csv" "$W/r$r/manifest.json" "$W/r$r.txt" "$W/r$r.log" "$R/r$r/"
done
python3 validation/fold-convergence/postprocess.py
