#!/usr/bin/env bash
# Paper Fig. 9 (fig:resp_sqr_csh): Yeoh square in planar extension, K_B = 1e-3, the paper mesh
# (32 cells per edge, 1089 nodes, given explicitly: the built-in scene's resolution is 10),
# a diagonal along x (init.rotate=[0,0,45], the stable orientation, ../square-orientation),
# regularized Stokeslet, direct sum. (a) the steady branch l(Ca) at c = 1e-4 by pseudo-arclength
# continuation in Ca from the flat rest state (`lamina continue --param ca`, folds located and
# written to manifest.json, no eigenvalues: --eigs 0); (b) the same for further c, whose two
# folds Ca_c (compact branch) and Ca_s (stretched branch) make the phase diagram.
# From the repository root:  bash validation/square-bistability/run.sh   (CS="1e-4 2e-4" for a subset)
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/square-bistability}
R=validation/square-bistability/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--set sheet.shape=square --set sheet.resolution=32 --set init.rotate=[0,0,45] --threads 1 --force"
# c|range and steps: the c = 1e-4 S-curve over a wide range; the phase-diagram runs only around
# the folds (smaller steps, so that two close folds are not stepped over)
cases=(
  "1e-4|--from 0.15 --to 0.30 --ds-max 0.4"
  "2e-4|--from 0.19 --to 0.25 --ds-max 0.3"
  "5e-5|--from 0.18 --to 0.24 --ds-max 0.4"
  "3e-4|--from 0.19 --to 0.25 --ds-max 0.3"
)
for cs in "${cases[@]}"; do
  c=${cs%%|*}; args=${cs#*|}
  if [ -n "${CS:-}" ] && [[ " $CS " != *" $c "* ]]; then continue; fi
  # shellcheck disable=SC2086
  $T $B continue --param ca $args --ds 0.02 --max-points 60 --eigs 0 \
    --set c=$c $S --out "$W/c$c" > "$W/c$c.txt" 2> "$W/c$c.log" || echo "c$c failed" >&2
  mkdir -p "$R/c$c"
  cp "$W/c$c/branch.csv" "$W/c$c/branch.svg" "$W/c$c/manifest.json" "$W/c$c.log" "$R/c$c/" || true
done
python3 validation/square-bistability/postprocess.py
