#!/usr/bin/env bash
# Instruction counts (valgrind callgrind, load-independent) of the default-rule steady state
# from rest, 20 rings, 1 thread, with the old and the new local part. Usage:
# bash validation/precond/callgrind.sh; writes results/callgrind.csv.
set -euo pipefail
cd "$(dirname "$0")/../.."
L=${LAMINA:-target/release/lamina}
R=validation/precond/results
mkdir -p "$R" runs/precond
echo "precond,rings,instructions,gmres_iterations,newton_steps" > "$R/callgrind.csv"
for pc in self near; do
  out=runs/precond/cg-$pc
  LAMINA_PRECOND=$pc RAYON_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file=runs/precond/cg-$pc.out \
    "$L" steady -q --threads 1 --out "$out" --force --set ca=0.3 --set sheet.resolution=20 \
    --set output.frames_every=0 2> runs/precond/cg-$pc.log
  ir=$(grep -m1 "^summary:" runs/precond/cg-$pc.out | awk '{print $2}')
  g=$(tail -n +2 "$out/newton.csv" | awk -F, '{s += $3} END {print s}')
  st=$(($(wc -l < "$out/newton.csv") - 2))
  echo "$pc,20,$ir,$g,$st" >> "$R/callgrind.csv"
done
cat "$R/callgrind.csv"
