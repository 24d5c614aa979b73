#!/usr/bin/env bash
# Stability along a branch against the branch without it (issue 25 item 6): the Yeoh c = 2e-5
# S-curve of the issue, `lamina continue --param ca --from 0.25 --to 0.45 --set c=2e-5`, with
# --eigs 0 and --eigs 3 (the default: every eigenvalue right of -0.05 and the certain count at
# every point), one after the other in this one run, on 10 rings and on the paper mesh (20 rings).
# Mobility applications are read from each manifest (load-independent); wall seconds too.
# From the repository root, after `cargo build --release`:
#   bash validation/branch-stability-cost/run.sh [10|20|all]
set -euo pipefail
cd "$(dirname "$0")/../.."
D=validation/branch-stability-cost
R=$D/results
mkdir -p "$R"
BIN=${LAMINA:-target/release/lamina}
which=${1:-all}
grep -m1 'model name' /proc/cpuinfo > "$R/cpu.txt"
nproc >> "$R/cpu.txt"
run() { # rings eigs
  local rings=$1 e=$2 out=$R/r${1}_eigs$2
  local res=()
  [ "$rings" = 20 ] || res=(--set "sheet.resolution=$rings")
  /usr/bin/time -f "wall_s=%e maxrss_kb=%M" -o "$out.time" \
    "$BIN" continue --param ca --from 0.25 --to 0.45 --set c=2e-5 "${res[@]}" \
      --branches 1 --threads 1 --eigs "$e" --out "$out" --force -q > "$out.log" 2>&1
  cp "$out/branch.csv" "$out.branch.csv"
  cp "$out/manifest.json" "$out.manifest.json"
  rm -rf "$out"
}
for rings in 10 20; do
  [ "$which" = all ] || [ "$which" = "$rings" ] || continue
  run "$rings" 0
  run "$rings" 3
done
python3 "$D/summary.py" "$R" | tee "$R/summary.md"
