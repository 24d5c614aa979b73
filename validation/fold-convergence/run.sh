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
# SHAPE=square|rectangle (issue 28): the planar square with a diagonal on x (init.rotate =
# [0, 0, 45], the stable orientation, ../critical-ca-shapes) or the rectangle with its long edge on
# x; RINGS are then cells (the square's per edge, the rectangle's on the short edge), cases
# <shape>-r<cells> and <shape>-k<kappa>-r<cells>, from FROM (default 0.15) to TO (default 0.3).
SHAPE=${SHAPE:-disc}
S=(); SP=""; T=0.36
case $SHAPE in
  disc) ;;
  square) S=(--set sheet.shape=square --set "init.rotate=[0,0,45]"); SP=square-; T=0.3 ;;
  rectangle) S=(--set sheet.shape=rectangle); SP=rectangle-; T=0.3 ;;
  *) echo "SHAPE must be disc, square or rectangle, got $SHAPE" >&2; exit 2 ;;
esac
K=(); P=r; F=0.32
if [ "$SHAPE" != disc ]; then F=0.15; fi
if [ -n "${KAPPA:-}" ]; then K=(--set hydro.kappa="$KAPPA"); P="k$KAPPA-r"; if [ "$SHAPE" = disc ]; then F=0.2; fi; fi
FROM=${FROM:-$F}
TO=${TO:-$T}
for r in $RINGS; do
  c=$SP$P$r
  /usr/bin/time -f wall_s=%e,maxrss_kb=%M $B continue --param ca --from "$FROM" --to "$TO" --ds 0.02 --max-points 16 --eigs 0 \
    --set sheet.resolution=$r "${S[@]}" "${K[@]}" --threads 1 --force --out "$W/$c" > "$W/$c.txt" 2> "$W/$c.log"
  mkdir -p "$R/$c"
  cp "$W/$c/branch.csv" "$W/$c/manifest.json" "$W/$c.txt" "$W/$c.log" "$R/$c/"
done
python3 validation/fold-convergence/postprocess.py
python3 validation/fold-convergence/series.py
