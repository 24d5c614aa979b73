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
# KAPPA=value: hydro.kappa fixed (cases k<value>-r<rings>, from Ca = FROM, default 0.2, since a
# larger blob lowers the fold); default: kappa l_min = 2.1842 (cases r<rings>, from 0.32)
K=(); P=r; F=0.32
if [ -n "${KAPPA:-}" ]; then K=(--set hydro.kappa="$KAPPA"); P="k$KAPPA-r"; F=0.2; fi
FROM=${FROM:-$F}
for r in $RINGS; do
  c=$P$r
  /usr/bin/time -f wall_s=%e,maxrss_kb=%M $B continue --param ca --from "$FROM" --to 0.36 --ds 0.02 --max-points 16 --eigs 0 \
    --set sheet.resolution=$r "${K[@]}" --threads 1 --force --out "$W/$c" > "$W/$c.txt" 2> "$W/$c.log"
  mkdir -p "$R/$c"
  cp "$W/$c/branch.csv" "$W/$c/manifest.json" "$W/$c.txt" "$W/$c.log" "$R/$c/"
done
python3 validation/fold-convergence/postprocess.py
