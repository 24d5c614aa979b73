#!/usr/bin/env bash
# The search for a third preconditioner level (issue 28 item 1 (a)): GMRES iterations per Newton
# step at a fixed blob with the coarse level's mesh and the near field's radius varied.
# Disc, planar extension, neo-Hookean, K_B = 1e-3, direct sum (FMM at 56 rings), --eigs 0.
#
# Usage: bash validation/precond/third.sh CASE...
#   CASE = NAME:RINGS:FROM:PRECOND:COARSE:SERIES
#     NAME     run name (results/third/NAME/newton.csv)
#     FROM     `rest` or the NAME of an earlier run (pure Newton, --dt0 1e6, from its state)
#     PRECOND  LAMINA_PRECOND (self, near, near@R for near:R); COARSE: LAMINA_COARSE (auto, off, N)
#     SERIES   B (hydro.kappa = 43.684, Ca = 0.3), B2 (hydro.kappa = 21.842, Ca = 0.25) or
#              KAPPA/CA (e.g. 5.5/0.1: hydro.kappa = 5.5, Ca = 0.1)
# The cases of README.md ("A third level"), in order:
#   k20:20:rest:self:auto:B k28:28:k20:near:auto:B k40:40:k28:near:auto:B
#   k40n20:40:k28:near:20:B k40s20:40:k28:self:20:B k56n20:56:k40:near:20:B
#   b10:10:rest:self:auto:B2 b14:14:b10:self:auto:B2 b20:20:b14:near:auto:B2 b28:28:b20:near:auto:B2
#   b40n3:40:b28:near:auto:B2 b40n2:40:b28:near@2:auto:B2 b40n15:40:b28:near@1.5:auto:B2
#   b40n2c20:40:b28:near@2:20:B2
#   s10k78n:10:rest:near:auto:7.8/0.2 s10k55n:10:rest:near:auto:5.5/0.2
#   s10k55s:10:rest:self:auto:5.5/0.2 s10k55n1:10:rest:near:auto:5.5/0.1
#   s10k55s1:10:rest:self:auto:5.5/0.1 s10k55n1off:10:rest:near:off:5.5/0.1 s10k55s1off:10:rest:self:off:5.5/0.1
# (the stagnating ones were stopped by hand or by a 200-300 s limit: `timeout` around the call)
# Environment: LAMINA (binary, default target/release/lamina), RUNS (run folders, default
# runs/precond-third).
set -euo pipefail
cd "$(dirname "$0")/../.."
L=${LAMINA:-target/release/lamina}
RUNS=${RUNS:-runs/precond-third}
R=validation/precond/results/third
mkdir -p "$RUNS" "$R"
export RAYON_NUM_THREADS=2
[[ -f $R/timings.csv ]] || echo "name,rings,from,precond,coarse,series,wall_s,user_s,max_rss_kb,load_1min_at_start,start_utc" > "$R/timings.csv"
for arg in "$@"; do
  IFS=: read -r name n from pc co series <<< "$arg"; pc=${pc//@/:}
  case $series in
    B) set_k=(--set hydro.kappa=43.684 --set ca=0.3) ;;
    B2) set_k=(--set hydro.kappa=21.842 --set ca=0.25) ;;
    */*) set_k=(--set hydro.kappa="${series%/*}" --set ca="${series#*/}") ;;
    *) echo "unknown series $series (B, B2 or KAPPA/CA)"; exit 2 ;;
  esac
  b=direct; [[ $n -ge 56 ]] && b=fmm
  start=(); [[ $from != rest ]] && start=(--dt0 1e6 --set init.from="$RUNS/$from")
  load=$(cut -d' ' -f1 /proc/loadavg); su=$(date -u +%FT%TZ)
  echo "== $name ($n rings, from $from, $pc, coarse $co, $series; $su, load $load)"
  LAMINA_PRECOND=$pc LAMINA_COARSE=$co /usr/bin/time -f "%e %U %M" -o "$RUNS/time.txt" \
    "$L" steady -q --threads 2 --out "$RUNS/$name" --force --set sheet.resolution="$n" \
    --set output.frames_every=0 --set hydro.backend="$b" --eigs 0 "${set_k[@]}" "${start[@]}" || true
  read -r wall user rss < "$RUNS/time.txt" || true
  echo "$name,$n,$from,$pc,$co,$series,$wall,$user,$rss,$load,$su" >> "$R/timings.csv"
  mkdir -p "$R/$name"
  for f in newton.csv manifest.json scene.toml; do cp "$RUNS/$name/$f" "$R/$name/" 2>/dev/null || true; done
done
