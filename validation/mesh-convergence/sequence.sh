#!/usr/bin/env bash
# Mesh sequencing (issue 9 item 5): a steady state of a fine disc that has left the plane, reached
# through a chain of meshes. The first level runs Newton straight from the tilted start
# (init.rotate = [30, 15, 0]); each next level starts from the previous level's steady state,
# interpolated onto its mesh (init.from a run on another sheet.resolution), with --dt0 1e6 (pure
# Newton: the state is already near the steady one).
# Usage: bash validation/mesh-convergence/sequence.sh 20 40 80 160 224
# START=rest: the first level from the flat rest state instead (the mirror-symmetric, weakly
# unstable from-rest branch; cases restseq-N). KAPPA=43.684: hydro.kappa fixed at that value
# (the 20-ring default) instead of kappa l_min = 2.1842 (cases kseq-N, series B; with START=rest).
# SERIES=name: another case prefix (e.g. SERIES=k2seq KAPPA=21.842, series B2, the 10-ring value).
# CA=value: another capillary number than 0.3 (e.g. SERIES=k2ca25seq KAPPA=21.842 CA=0.25, series
# B2 below its fold: at kappa = 21.842 Ca_c falls below 0.3 from 20 rings on, ../fold-convergence).
# Backend: direct below 56 rings, fmm (hydro.tol = 1e-6) from 56 (then Newton's default tolerance
# is 1e-7, newton::FMM_RESIDUAL_FLOOR). Environment: LAMINA (binary), THREADS (default 1).
# Run folders: runs/mesh-convergence/seq-N; small files copied to results/seq-N/newton/; one line
# per level in results/sequence_timings.csv.
set -euo pipefail
cd "$(dirname "$0")/../.."
L=${LAMINA:-target/release/lamina}
START=${START:-tilt}
S=seq; [[ $START == rest ]] && S=restseq
KAPPA=${KAPPA:-}
K=(); [[ -n $KAPPA ]] && { K=(--set hydro.kappa="$KAPPA"); S=kseq; }
S=${SERIES:-$S}
T=${THREADS:-1}
CA=${CA:-0.3}
# EIGS=N: --eigs N for every level (default: lamina steady's own; EIGS=0 skips the stability part)
E=(); [[ -n ${EIGS:-} ]] && E=(--eigs "$EIGS")
export RAYON_NUM_THREADS=$T
RUNS=runs/mesh-convergence
R=validation/mesh-convergence/results
mkdir -p "$RUNS" "$R"
[[ -f $R/sequence_timings.csv ]] || echo "chain,rings,nodes,backend,from,wall_s,threads,load_1min_at_start,start_utc" > "$R/sequence_timings.csv"
chain=$(IFS=-; echo "$*")
prev=""
for n in "$@"; do
  b=direct; [[ $n -ge 56 ]] && b=fmm
  if [[ -z $prev ]]; then
    if [[ $START == rest ]]; then start=(); else start=(--set init.rotate=[30,15,0]); fi
  else
    start=(--dt0 1e6 --set init.from="$RUNS/$S-$prev")
  fi
  load=$(cut -d' ' -f1 /proc/loadavg); t0=$(date +%s.%N); su=$(date -u +%FT%TZ)
  echo "== $S-$n ($b, from ${prev:-the $START start}, $su, load $load)"
  $L steady -q --threads "$T" "${E[@]}" --out "$RUNS/$S-$n" --force --set ca="$CA" --set sheet.resolution="$n" \
    --set output.frames_every=0 --set hydro.backend=$b "${K[@]}" "${start[@]}"
  t1=$(date +%s.%N)
  echo "$S:$chain,$n,$((2*n*(n+1)+1)),$b,${prev:-$START},$(python3 -c "print(f'{$t1-$t0:.1f}')"),$T,$load,$su" >> "$R/sequence_timings.csv"
  mkdir -p "$R/$S-$n/newton"
  for f in observables.csv newton.csv manifest.json scene.toml; do cp "$RUNS/$S-$n/$f" "$R/$S-$n/newton/"; done
  prev=$n
done
