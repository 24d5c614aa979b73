#!/usr/bin/env bash
# The FMM's far-field error, seen in a simulation's observables (issue 9, item 3): the same imex
# run with the direct sum and with the FMM at several tolerances, over an interval where the forces
# are large and grow: the disc (neo-Hookean, K_B = 1e-3) tilted by init.rotate = [30, 15, 0], in
# planar extension at Ca = 0.5 (above Ca_c, so it stretches without bound), t = 0..4, over which l
# goes from 1.95 to about 9.3. Observables every 0.25 (the stepper lands on those times, so every
# run has the same rows). A second direct run at a 10x tighter rtol sizes the time-stepping error
# against which the far-field error is compared.
# Usage (from the repository root): bash validation/far-field/run.sh [CASE...]
#   CASE = direct | fmm-1e-6 | fmm-1e-4 | fmm-1e-3 | direct-rtol1e-5
# Environment: LAMINA (binary, default target/release/lamina), RINGS (default 80), THREADS (1).
# Run folders go to runs/far-field/ (not committed); observables.csv and manifest.json are copied
# to results/<rings>/<case>/, and results/timings.csv gets one line per run.
set -euo pipefail
cd "$(dirname "$0")/../.."
L=${LAMINA:-target/release/lamina}
N=${RINGS:-80}
T=${THREADS:-1}
export RAYON_NUM_THREADS=$T
RUNS=runs/far-field/$N
R=validation/far-field/results
mkdir -p "$RUNS" "$R/$N"
[[ -f $R/timings.csv ]] || echo "rings,case,wall_s,threads,load_1min_at_start,start_utc" > "$R/timings.csv"
cases=("$@")
[[ ${#cases[@]} -gt 0 ]] || cases=(direct fmm-1e-6 fmm-1e-4 fmm-1e-3 direct-rtol1e-5)
for c in "${cases[@]}"; do
  rtol=1e-4
  case $c in
    direct) h=(--set hydro.backend=direct) ;;
    direct-rtol1e-5) h=(--set hydro.backend=direct); rtol=1e-5 ;;
    fmm-*) h=(--set hydro.backend=fmm --set hydro.tol=${c#fmm-}) ;;
    *) echo "unknown case $c" >&2; exit 2 ;;
  esac
  [[ -d $R/$N/$c ]] && { echo "skip $c (results exist)"; continue; }
  load=$(cut -d' ' -f1 /proc/loadavg); start=$(date -u +%FT%TZ); t0=$(date +%s.%N)
  echo "== $N rings, $c ($start, load $load)"
  $L run -q --threads "$T" --out "$RUNS/$c" --force "${h[@]}" --set sheet.resolution="$N" \
    --set ca=0.5 --set init.rotate=[30,15,0] --set time.method=imex --set time.rtol=$rtol \
    --set stop.t_max=4 --set output.every=0.25 --set output.frames_every=0
  t1=$(date +%s.%N)
  mkdir -p "$R/$N/$c"
  cp "$RUNS/$c/observables.csv" "$RUNS/$c/manifest.json" "$R/$N/$c/"
  echo "$N,$c,$(python3 -c "print(f'{$t1-$t0:.1f}')"),$T,$load,$start" >> "$R/timings.csv"
done
