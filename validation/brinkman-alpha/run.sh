#!/usr/bin/env bash
# Paper Fig. 14 (fig:res_alpha): the Yeoh square (c = 1e-4, K_B = 1e-3, paper mesh: 32 cells per
# edge, 1089 nodes, given explicitly) with the node-node interactions screened by the Brinkmanlet
# (hydro.kernel = brinkman, screening hydro.alpha, self term the regularized one), planar
# (diagonal on x, init.rotate=[0,0,45]) and biaxial extension (mesh default orientation).
# Each case: the steady branch l(Ca) by `lamina continue --param ca` from the flat rest state,
# folds located (manifest.json), no eigenvalues (--eigs 0), direct sum.
# alpha = 0 (the regularized Stokeslet) is ../square-bistability/results/c1e-4 (planar) and the
# case reg_biaxial here. The Ca range of each case is set from where its transition lies (a
# probe at alpha = 10, Ca = 0.15 was already stretched, l = 23).
# a10_planar_fine: alpha = 10 again around its near-vertical rise (0.0644 < Ca < 0.0645 at the
# coarse steps) with 5 times smaller steps, to see whether a narrow fold pair was stepped over.
# a10_planar_check: the same around its two folds (0.06437 < Ca < 0.06439) with steps half as
# large again (ds <= 0.05) from another start: the fold pair independent of the step sequence.
# a1e-3_planar: the planar case of a1_planar with alpha = 1e-3 (lamina's Brinkman kernel near its
# alpha -> 0 limit, the Oseen tensor between nodes, unregularized), Ca bracketing the alpha = 0
# (regularized) folds: separates the unregularized near field from the screening at alpha = 1.
# From the repository root:  bash validation/brinkman-alpha/run.sh   (ONLY="a10_planar" for a subset)
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/brinkman-alpha}
R=validation/brinkman-alpha/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
S="--set sheet.shape=square --set sheet.resolution=32 --set c=1e-4 --threads 1 --force --eigs 0 --ds 0.02 --max-points 60"
P="--set init.rotate=[0,0,45]"
K="--set hydro.kernel=brinkman"
cases=(
  "a10_planar|--from 0.02 --to 0.15 $P $K --set hydro.alpha=10 --ds-max 0.5"
  "a100_planar|--from 0.005 --to 0.1 $P $K --set hydro.alpha=100 --ds-max 0.5"
  "a1_planar|--from 0.08 --to 0.22 $P $K --set hydro.alpha=1 --ds-max 0.5"
  "reg_biaxial|--from 0.26 --to 0.36 --set flow.kind=biaxial --ds-max 0.5"
  "a10_biaxial|--from 0.05 --to 0.15 --set flow.kind=biaxial $K --set hydro.alpha=10 --ds-max 0.5"
  "a100_biaxial|--from 0.005 --to 0.1 --set flow.kind=biaxial $K --set hydro.alpha=100 --ds-max 0.5"
  "a10_planar_fine|--from 0.062 --to 0.067 $P $K --set hydro.alpha=10 --ds-max 0.1"
  "a10_planar_check|--from 0.0643 --to 0.0645 $P $K --set hydro.alpha=10 --ds-max 0.05"
  "a1e-3_planar|--from 0.17 --to 0.24 $P $K --set hydro.alpha=1e-3 --ds-max 0.5"
  "a1_biaxial|--from 0.05 --to 0.45 --set flow.kind=biaxial $K --set hydro.alpha=1 --ds-max 0.5"
)
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then continue; fi
  # shellcheck disable=SC2086
  $T $B continue --param ca $args $S --out "$W/$name" > "$W/$name.txt" 2> "$W/$name.log" || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/branch.csv" "$W/$name/branch.svg" "$W/$name/manifest.json" "$W/$name.log" "$R/$name/" || true
done
python3 validation/brinkman-alpha/postprocess.py
