#!/usr/bin/env bash
# The preconditioner's coarse-mesh level (src/solve/coarse.rs): GMRES iterations and mobility
# applications of `lamina steady` (Ca = 0.3, disc, direct sum, 1 thread) with the coarse level
# (default rule: half the resolution, at most 300 coarse nodes) and without it
# (LAMINA_COARSE=off), from rest and from a tilted start, 10 to 80 rings.
# From the repository root:  bash validation/newton/coarse.sh [CASE...]   (CASE = rest-20-on, ...)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/newton-coarse}
R=validation/newton/results/coarse
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
cases=("$@")
if [ ${#cases[@]} -eq 0 ]; then
  cases=(rest-10-off rest-10-on rest-20-off rest-20-on rest-40-off rest-40-on tilt-10-off tilt-10-on
         tilt-20-off tilt-20-on tilt-40-on rest-80-on tilt-40-off rest-80-off)
fi
for c in "${cases[@]}"; do
  IFS=- read -r start rings mode <<< "$c"
  [ -f "$R/$c.txt" ] && continue
  extra=""
  [ "$start" = tilt ] && extra="--set init.rotate=[30,15,0]"
  if [ "$mode" = off ]; then export LAMINA_COARSE=off; else unset LAMINA_COARSE; fi
  # shellcheck disable=SC2086
  /usr/bin/time -f "wall_s=%e maxrss_kb=%M" $B steady --threads 1 --force --set ca=0.3 \
    --set sheet.resolution="$rings" --set output.frames_every=0 $extra --out "$W/$c" > "$W/$c.txt" 2>&1
  echo "load_1min=$(cut -d' ' -f1 /proc/loadavg)" >> "$W/$c.txt"
  mkdir -p "$R/$c"
  cp "$W/$c/newton.csv" "$W/$c/manifest.json" "$R/$c/"
  cp "$W/$c.txt" "$R/$c.txt"
done
