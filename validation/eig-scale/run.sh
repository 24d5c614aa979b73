#!/usr/bin/env bash
# Issue 25 item 6: the time of the stability computation (the certain count of the rightmost
# eigenvalues, `lamina steady --eigs 3`, default threshold -0.05) of a ~1e5-node disc steady state,
# with the FMM backend, and its growth from 20 rings up.
#
#   bash validation/eig-scale/run.sh states 20 40 80 160 224   # the steady states (no eigenvalues)
#   bash validation/eig-scale/run.sh eigs 20 40 80             # the eigenvalues at each level (FMM)
#
# states: the mesh-sequenced tilted-start chain of ../mesh-convergence/sequence.sh (series A-seq):
# Newton from init.rotate = [30, 15, 0] on the first level, each next level from the previous
# level's steady state (init.from, --dt0 1e6); backend direct below 56 rings, fmm from 56 on
# (hydro.tol 1e-6 by default); --eigs 0.
# eigs: `lamina steady --eigs 3` from the level's state with hydro.backend = fmm on every level
# (Newton finds the state converged, or polishes it in a step where the state came from the
# direct sum), under /usr/bin/time -v (peak resident memory). The manifest has the eigenvalue
# solve's wall time and work (inner solves, GMRES iterations, operator applications).
# PREV=N (states): start the chain from the existing level N (e.g. PREV=80 ... states 160 224).
# TAG=-x: append -x to the eigenvalue run's case name (another build, kept beside the first).
# BACKEND=direct: the same with the direct sum (case eig-N-direct; the check that the FMM's
# eigenvalues are the direct sum's to the FMM's accuracy).
# Scene: the built-in default (disc, planar extension, Ca = 0.2; ../mesh-convergence used 0.3).
# Environment: LAMINA (binary, default target/release/lamina), THREADS (default 2), STATES (folder
# of the big run folders, default runs/eig-scale; this session used /work/eigscale-states, outside
# the repository). Small outputs are copied to validation/eig-scale/results/<case>/; one line per
# run in results/timings.csv.
set -euo pipefail
cd "$(dirname "$0")/../.."
L=${LAMINA:-target/release/lamina}
T=${THREADS:-2}
S=${STATES:-runs/eig-scale}
R=validation/eig-scale/results
export RAYON_NUM_THREADS=$T
mkdir -p "$S" "$R"
[[ -f $R/timings.csv ]] || echo "case,rings,nodes,backend,wall_s,threads,load_1min_start,load_1min_end,start_utc,end_utc" > "$R/timings.csv"
stage=$1; shift
run() { # case rings backend args...
  local c=$1 n=$2 b=$3; shift 3
  local load0 t0 su load1
  load0=$(cut -d' ' -f1 /proc/loadavg); t0=$(date +%s.%N); su=$(date -u +%FT%TZ)
  echo "== $c ($b, $su, load $load0)"
  mkdir -p "$R/$c"
  /usr/bin/time -v -o "$R/$c/time-v.txt" nice -n 5 "$L" steady --threads "$T" --out "$S/$c" --force \
    --set sheet.resolution="$n" --set output.frames_every=0 --set hydro.backend="$b" "$@" 2>&1 | tee "$R/$c/log.txt"
  load1=$(cut -d' ' -f1 /proc/loadavg)
  echo "$c,$n,$((2*n*(n+1)+1)),$b,$(python3 -c "print(f'{$(date +%s.%N)-$t0:.1f}')"),$T,$load0,$load1,$su,$(date -u +%FT%TZ)" >> "$R/timings.csv"
  for f in eigenvalues.csv newton.csv manifest.json scene.toml observables.csv; do
    [[ -f $S/$c/$f ]] && cp "$S/$c/$f" "$R/$c/"
  done
  return 0
}
prev=${PREV:-}
for n in "$@"; do
  case $stage in
    states)
      b=direct; [[ $n -ge 56 ]] && b=fmm
      if [[ -z $prev ]]; then start=(--set init.rotate=[30,15,0]); else start=(--dt0 1e6 --set init.from="$S/seq-$prev"); fi
      run "seq-$n" "$n" "$b" --eigs 0 "${start[@]}"
      prev=$n ;;
    eigs)
      b=${BACKEND:-fmm}; c=eig-$n; [[ $b == fmm ]] || c=eig-$n-$b; c=$c${TAG:-}
      run "$c" "$n" "$b" --eigs 3 --dt0 1e6 --set init.from="$S/seq-$n" ;;
    *) echo "stage: states or eigs" >&2; exit 2 ;;
  esac
done
