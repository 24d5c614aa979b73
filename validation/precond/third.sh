#!/usr/bin/env bash
# The search for a third preconditioner level (issue 28 item 1 (a)): GMRES iterations per Newton
# step at a fixed blob with the coarse level's mesh and the near field's radius varied.
# Disc, planar extension, neo-Hookean, K_B = 1e-3, direct sum (FMM at 56 rings), --eigs 0.
#
# Usage: bash validation/precond/third.sh CASE...
#   CASE = NAME:RINGS:FROM:PRECOND:COARSE:SERIES
#     NAME     run name (results/third/NAME/newton.csv)
#     FROM     `rest` or the NAME of an earlier run (pure Newton, --dt0 1e6, from its state)
#     PRECOND  LAMINA_PRECOND (self, near, near:R); COARSE: LAMINA_COARSE (auto, off, N)
#     SERIES   B (hydro.kappa = 43.684, Ca = 0.3) or B2 (hydro.kappa = 21.842, Ca = 0.25)
# The cases of README.md ("A third level"), in order:
#   k20:20:rest:self:auto:B k28:28:k20:near:auto:B k40:40:k28:near:auto:B
#   k40n20:40:k28:near:20:B k40s20:40:k28:self:20:B k56n20:56:k40:near:20:B
#   b10:10:rest:self:auto:B2 b14:14:b10:self:auto:B2 b20:20:b14:near:auto:B2 b28:28:b20:near:auto:B2
#   b40n2:40:b28:near:2:B2 ...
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
  IFS=: read -r name n from pc co series <<< "$arg"
  case $series in
    B) set_k=(--set hydro.kappa=43.684 --set ca=0.3) ;;
    B2) set_k=(--set hydro.kappa=21.842 --set ca=0.25) ;;
    *) echo "unknown series $series (B or B2)"; exit 2 ;;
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
