#!/usr/bin/env bash
# Mesh convergence of the steady disc in planar extension, neo-Hookean, K_B = 1e-3, Ca = 0.3
# (issue 9 item 4). Usage: bash validation/mesh-convergence/run.sh [CASE...]
#   CASE = tilt-N      imex from init.rotate=[30,15,0] to t = 12, then Newton (--dt0 1e6)
#          rest-N      Newton from the flat rest state, kappa l_min = 2.1842 (default)
#          kfix-N      Newton from the flat rest state, fixed kappa = 43.684 (the 20-ring value)
#          restfmm-N   rest-N with hydro.backend = fmm (tol 1e-6)
#          newton-N    Newton straight from init.rotate=[30,15,0] (no imex), default --dt0 (0.1)
#   default: the cases of the README, in the order they were run.
# Run folders go to runs/mesh-convergence/ (not committed); the small files are copied to
# results/<case>/ and results/timings.csv gets one line per command. A case with results is skipped.
# Environment: LAMINA (binary, default target/release/lamina), THREADS (default 1).
set -euo pipefail
cd "$(dirname "$0")/../.."
L=${LAMINA:-target/release/lamina}
T=${THREADS:-1}
export RAYON_NUM_THREADS=$T
RUNS=runs/mesh-convergence
R=validation/mesh-convergence/results
mkdir -p "$RUNS" "$R"
[[ -f $R/timings.csv ]] || echo "case,stage,rings,nodes,backend,wall_s,threads,load_1min_at_start,start_utc" > "$R/timings.csv"

common() { # rings
  echo --set ca=0.3 --set sheet.resolution=$1 --set output.frames_every=0
}
# From 56 rings (FMM, hydro.tol = 1e-6) Newton stalls at a relative residual ~9e-9 (the FMM's
# error), so the 56-ring runs asked for 1e-8 instead of the default 1e-10. Since session 7
# `lamina steady`'s default with the FMM is 0.1 * hydro.tol = 1e-7 (newton::FMM_RESIDUAL_FLOOR),
# which the runs from 80 rings up use.
ntol() { if [[ $1 -eq 56 ]]; then echo --tol 1e-8; fi; }
backend_for() { if [[ $1 -ge 56 ]]; then echo fmm; else echo direct; fi; }

timed() { # case stage rings backend -- command...
  local c=$1 s=$2 n=$3 b=$4; shift 5
  local load; load=$(cut -d' ' -f1 /proc/loadavg)
  local t0; t0=$(date +%s.%N); local start; start=$(date -u +%FT%TZ)
  "$@"
  local t1; t1=$(date +%s.%N)
  echo "$c,$s,$n,$((2*n*(n+1)+1)),$b,$(python3 -c "print(f'{$t1-$t0:.1f}')"),$T,$load,$start" >> "$R/timings.csv"
}

keep() { # run-folder case-folder
  mkdir -p "$2"
  for f in observables.csv newton.csv manifest.json scene.toml; do
    [[ -f $1/$f ]] && cp "$1/$f" "$2/"
  done
  return 0
}

run_case() {
  local c=$1 kind=${1%-*} n=${1##*-}
  [[ -d $R/$c ]] && { echo "skip $c (results exist)"; return; }
  echo "== $c ($(date -u +%T), load $(cut -d' ' -f1 /proc/loadavg))"
  local b; b=$(backend_for "$n")
  case $kind in
    tilt)
      timed "$c" imex "$n" "$b" -- $L run -q --threads "$T" --out "$RUNS/$c-imex" --force $(common "$n") \
        --set hydro.backend=$b --set time.method=imex --set time.rtol=1e-4 --set init.rotate=[30,15,0] \
        --set stop.t_max=12 --set output.every=1
      keep "$RUNS/$c-imex" "$R/$c/imex"
      timed "$c" newton "$n" "$b" -- $L steady -q --threads "$T" $(ntol "$n") --dt0 1e6 --out "$RUNS/$c-newton" --force \
        $(common "$n") --set hydro.backend=$b --set init.from="$RUNS/$c-imex"
      keep "$RUNS/$c-newton" "$R/$c/newton" ;;
    rest|kfix|restfmm)
      local extra=""
      [[ $kind == kfix ]] && extra="--set hydro.kappa=43.684"
      [[ $kind == restfmm ]] && b=fmm
      timed "$c" newton "$n" "$b" -- $L steady -q --threads "$T" $(ntol "$n") --out "$RUNS/$c" --force $(common "$n") \
        --set hydro.backend=$b $extra
      keep "$RUNS/$c" "$R/$c/newton" ;;
    newton)
      timed "$c" newton "$n" "$b" -- $L steady -q --threads "$T" $(ntol "$n") --out "$RUNS/$c" --force \
        $(common "$n") --set hydro.backend=$b --set init.rotate=[30,15,0]
      keep "$RUNS/$c" "$R/$c/newton" ;;
    eigtilt|eigrest)
      # the rightmost eigenvalues at the state of tilt-N / rest-N: the Newton solve is repeated
      # (a steady run's folder can't be init.from: "checkpoint.json: h = 0 (must be finite and > 0)")
      local from=(--dt0 1e6 --set init.from="$RUNS/tilt-$n-imex"); [[ $kind == eigrest ]] && from=()
      timed "$c" eigs "$n" "$b" -- $L steady -q --threads "$T" $(ntol "$n") --eigs 4 --out "$RUNS/$c" --force \
        $(common "$n") --set hydro.backend=$b "${from[@]}"
      keep "$RUNS/$c" "$R/$c/newton" ;;
    long)
      # the tilted imex run continued to t = 3000 (no steady stop): where does it settle?
      timed "$c" imex "$n" "$b" -- $L run -q --threads "$T" --out "$RUNS/$c" --force $(common "$n") \
        --set hydro.backend=$b --set time.method=imex --set time.rtol=1e-4 --set init.rotate=[30,15,0] \
        --set stop.t_max=3000 --set stop.steady_tol=0 --set output.every=10
      keep "$RUNS/$c" "$R/$c/imex" ;;
    imexstep)
      # cost per imex step on the tilted start (t = 0..1), for the scaling estimate of item 5
      timed "$c" imex "$n" "$b" -- $L run -q --threads "$T" --out "$RUNS/$c" --force $(common "$n") \
        --set hydro.backend=$b --set time.method=imex --set time.rtol=1e-4 --set init.rotate=[30,15,0] \
        --set stop.t_max=1 --set output.every=0.25
      keep "$RUNS/$c" "$R/$c/imex" ;;
    *) echo "unknown case $c"; exit 2 ;;
  esac
}

cases=("$@")
if [[ ${#cases[@]} -eq 0 ]]; then
  cases=(tilt-10 tilt-14 rest-10 rest-14 rest-20 rest-28 rest-40 kfix-10 kfix-14 kfix-20 kfix-28 kfix-40
         restfmm-40 tilt-20 tilt-28 rest-56 eigtilt-14 eigrest-14 long-10 long-14 rest-80
         imexstep-40 imexstep-56 imexstep-80
         newton-100 rest-113 rest-160 newton-224)
fi
for c in "${cases[@]}"; do run_case "$c"; done
python3 validation/mesh-convergence/table.py "$R" > validation/mesh-convergence/results/table.md
