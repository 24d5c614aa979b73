#!/usr/bin/env bash
# The near-field local preconditioner (issue 28 item 1): GMRES iterations per Newton step with
# the old local part (LAMINA_PRECOND=self: a I - L - (m0/Ca) K) and the new one
# (LAMINA_PRECOND=near: the near-field Schwarz inverse, src/solve/nearfield.rs), under the default
# blob rule (kappa l_min = 2.1842) and at the fixed blob kappa = 43.684 (the 20-ring value).
# Disc, planar extension, neo-Hookean, K_B = 1e-3, Ca = 0.3.
#
# Usage: bash validation/precond/run.sh CASE...
#   CASE = base20        default rule, 20 rings from rest, self and near alternately, twice
#                        (the default path's iterations and time, in one run)
#          CHAIN:PC:N,N,...  a mesh-sequencing chain (as validation/mesh-convergence/sequence.sh):
#                        the first level from the flat rest state, each next level pure Newton
#                        (--dt0 1e6) from the previous level's steady state. CHAIN = rule (default
#                        blob rule) or kfix (hydro.kappa = 43.684); PC = self or near.
#                        Backend: direct below 56 rings, fmm (hydro.tol = 1e-6) from 56.
# Run folders go to runs/precond/; newton.csv, manifest.json and scene.toml are copied to
# results/<chain>-<pc>-<N>/, and results/timings.csv gets one line per command. A level whose
# results and run folder exist is skipped (its run folder starts the next level), so a chain
# can be extended: kfix:near:20,28,40,56,80 after kfix:near:20,28,40,56 runs only 80.
# Environment: LAMINA (binary, default target/release/lamina), THREADS (default 2).
set -euo pipefail
cd "$(dirname "$0")/../.."
L=${LAMINA:-target/release/lamina}
T=${THREADS:-2}
export RAYON_NUM_THREADS=$T
RUNS=runs/precond
R=validation/precond/results
mkdir -p "$RUNS" "$R"
[[ -f $R/timings.csv ]] || echo "case,precond,rings,nodes,backend,from,wall_s,user_s,max_rss_kb,threads,load_1min_at_start,start_utc" > "$R/timings.csv"

one() { # case pc rings backend from out -- args...
  local c=$1 pc=$2 n=$3 b=$4 from=$5 out=$6; shift 7
  local load; load=$(cut -d' ' -f1 /proc/loadavg); local su; su=$(date -u +%FT%TZ)
  echo "== $c $pc $n ($b, from $from, $su, load $load)"
  LAMINA_PRECOND=$pc /usr/bin/time -f "%e %U %M" -o "$RUNS/time.txt" \
    "$L" steady -q --threads "$T" --out "$out" --force --set ca=0.3 --set sheet.resolution="$n" \
    --set output.frames_every=0 --set hydro.backend="$b" "$@"
  read -r wall user rss < "$RUNS/time.txt"
  echo "$c,$pc,$n,$((2*n*(n+1)+1)),$b,$from,$wall,$user,$rss,$T,$load,$su" >> "$R/timings.csv"
  local keep=$R/$(basename "$out"); mkdir -p "$keep"
  for f in newton.csv manifest.json scene.toml; do cp "$out/$f" "$keep/"; done
}

for arg in "$@"; do
  case $arg in
    base20)
      for rep in 1 2; do for pc in self near; do
        one base20 "$pc" 20 direct rest "$RUNS/base20-$pc-rep$rep" --
      done; done ;;
    *:*:*)
      IFS=: read -r chain pc levels <<< "$arg"
      K=(); [[ $chain == kfix ]] && K=(--set hydro.kappa=43.684)
      [[ $chain == rule || $chain == kfix ]] || { echo "unknown chain $chain"; exit 2; }
      prev=""
      for n in ${levels//,/ }; do
        b=direct; [[ $n -ge 56 ]] && b=fmm
        if [[ -z $prev ]]; then start=(); from=rest; else start=(--dt0 1e6 --set init.from="$RUNS/$chain-$pc-$prev"); from=$chain-$pc-$prev; fi
        if [[ -f $R/$chain-$pc-$n/newton.csv && -d $RUNS/$chain-$pc-$n ]]; then
          echo "skip $chain-$pc-$n (results exist; its run folder starts the next level)"
        else
          one "$chain" "$pc" "$n" "$b" "$from" "$RUNS/$chain-$pc-$n" -- "${K[@]}" "${start[@]}"
        fi
        prev=$n
      done ;;
    *) echo "unknown case $arg"; exit 2 ;;
  esac
done
python3 validation/precond/table.py "$R" > validation/precond/results/table.md
