#!/usr/bin/env bash
# Yeoh disc (c = 2e-5), planar extension: both folds (Ca_c, the compact branch turns; Ca_s, the
# stretched branch turns) against the mesh, the same continuation options on every mesh:
#  1. default regularization, kappa l_min = 2.1842 (the blob shrinks with the mesh): 20 (paper
#     mesh), 21 (+10% elements), 22, 28, 40 rings, and 14 (coarser, for the order);
#  2. the paper mesh's kappa = 2.1842 / 0.05 = 43.684 kept fixed while refining (discretization
#     alone): 28 and 40 rings (the 20-ring run is the same as in 1).
# From the repository root:  bash validation/stretched-resolution/run.sh
# (LAMINA=path/to/lamina for a built binary; WORK=folder for the full run folders;
#  RINGS / KRINGS = the ring counts of 1 / 2.) One lamina process at a time, 1 thread.
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/stretched-resolution}
R=validation/stretched-resolution/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
case_run() {  # NAME RINGS FROM [extra --set ...]
  local d=$1 n=$2 from=$3; shift 3
  { date -u +%FT%TZ; uptime; nproc; } > "$W/$d.uptime"
  $B mesh --resolution "$n" --json > "$W/$d.mesh.txt" 2>&1 || true
  $T $B continue --param ca --from "$from" --to 0.35 --ds 0.02 --ds-max 0.3 --max-points 80 --eigs 0 \
    --set c=2e-5 --set sheet.resolution="$n" "$@" --threads 1 --force --out "$W/$d" > "$W/$d.txt" 2> "$W/$d.log"
  mkdir -p "$R/$d"
  cp "$W/$d/branch.csv" "$W/$d/manifest.json" "$W/$d.txt" "$W/$d.log" "$W/$d.uptime" "$W/$d.mesh.txt" "$R/$d/"
}
for n in ${RINGS:-20 21 22 28 40 14}; do case_run "r$n" "$n" 0.25; done
# fixed kappa: Ca_s fell by 0.043 from 20 to 28 rings, so at 40 rings it was expected below 0.25
# (the branch would leave the range on the middle branch): 40 rings starts at Ca = 0.20
for n in ${KRINGS:-28 40}; do
  case_run "r${n}_k20" "$n" "$([ "$n" -ge 40 ] && echo 0.20 || echo 0.25)" --set hydro.kappa=43.684
done
python3 validation/stretched-resolution/postprocess.py
