#!/usr/bin/env bash
# Issue 8 item 7 speed targets, on an otherwise idle machine, --threads 2, direct sum, the
# paper's disc (20 rings, 841 nodes):
#   1. a steady state from rest at Ca = 0.3 (target <= 1 s), three runs;
#   2. the whole c = 2e-5 S-curve from Ca = 0.2 to 0.45, both folds (target <= 300 s).
# From the repository root:  bash validation/newton/speed.sh   (LAMINA=path to use a built binary)
# Writes validation/newton/results/speed/{steady-N,scurve}.txt (the run's summary lines, `time`,
# and the load average before and after).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
R=validation/newton/results/speed
W=${WORK:-runs/newton-speed}
mkdir -p "$R" "$W"
T="/usr/bin/time -f wall_s=%e,user_s=%U,maxrss_kb=%M"
for i in 1 2 3; do
  { echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
    $T "$B" steady --out "$W/steady-$i" --force --set ca=0.3 --set sheet.resolution=20 --threads 2 2>&1 | grep -v '^  step'
    echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"; } > "$R/steady-$i.txt" 2>&1
  cp "$W/steady-$i/newton.csv" "$R/steady-$i-newton.csv"
done
{ echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
  $T "$B" continue --threads 2 --param ca --from 0.2 --to 0.45 --ds 0.02 --ds-max 0.3 --max-points 80 --eigs 0 \
    --set c=2e-5 --set sheet.resolution=20 --out "$W/scurve" --force 2>&1 | grep -v '^  ca = '
  echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"; } > "$R/scurve.txt" 2>&1
cp "$W/scurve/branch.csv" "$R/scurve-branch.csv"
grep -o '"mobility_applications": [0-9]*' "$W/scurve/manifest.json" >> "$R/scurve.txt"
cat "$R"/steady-*.txt "$R/scurve.txt"
