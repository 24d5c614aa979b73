#!/usr/bin/env bash
# Issue 28 item 3 ("steady states fast"): the paper-mesh steady state from rest (20 rings, 841
# nodes, Ca = 0.3, planar extension, direct sum, `--eigs 0`: no stability in the timing) against
# bs32 time stepping to its steady state (`stop.steady_tol` 1e-4, the default), in ONE run:
#   1. wall and user CPU on 2 threads, the runs interleaved (before, after, bs32) x REPS;
#   2. instruction counts (valgrind callgrind, 1 thread: load-independent) of the three.
# "before" is a binary built from the commit before the change (LAMINA_BEFORE; skipped if unset).
# From the repository root:  LAMINA_BEFORE=/path/to/old/lamina bash validation/newton/fast.sh
# Writes validation/newton/results/fast/{runs.csv,callgrind.csv,env.txt} and the runs' newton.csv
# (RESULTS=DIR: another folder; CALLGRIND=0: the timed runs only).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
A=${LAMINA:-./target/release/lamina}
BEF=${LAMINA_BEFORE:-}
R=${RESULTS:-validation/newton/results/fast}
W=${WORK:-runs/newton-fast}
REPS=${REPS:-3}
mkdir -p "$R" "$W"
COMMON=(--set ca=0.3 --set sheet.resolution=20)
{ grep -m1 'model name' /proc/cpuinfo; nproc; echo "after: $("$A" --version)";
  [ -n "$BEF" ] && echo "before: $("$BEF" --version)"; date -u; } > "$R/env.txt"
run() { # tag binary threads kind -> one csv row
  local tag=$1 bin=$2 th=$3 kind=$4 out="$W/$1" load t
  load=$(cut -d' ' -f1 /proc/loadavg)
  if [ "$kind" = steady ]; then
    /usr/bin/time -f "%e,%U" -o "$W/time" "$bin" steady -q --out "$out" --force "${COMMON[@]}" --eigs 0 --threads "$th" > "$W/$tag.log" 2>&1
  else
    /usr/bin/time -f "%e,%U" -o "$W/time" "$bin" run -q --out "$out" --force "${COMMON[@]}" --set time.method=bs32 --threads "$th" > "$W/$tag.log" 2>&1
  fi
  t=$(tail -1 "$W/time")
  python3 - "$out" "$tag" "$kind" "$t" "$load" <<'PY'
import csv, json, sys
out, tag, kind, t, load = sys.argv[1:]
m = json.load(open(f"{out}/manifest.json"))
if kind == "steady":
    rows = list(csv.DictReader(open(f"{out}/newton.csv")))
    steps, gm = len(rows) - 1, sum(int(r["gmres_iters"]) for r in rows[1:])
    fz = sum(int(r.get("factorized", 1)) for r in rows[1:])
    apps, l = m["mobility_applications"], float(rows[-1]["l"])
else:
    steps, gm, fz = m["steps"], 0, 0
    apps, l = "", m["last"]["l"]
print(f"{tag},{kind},{t},{load},{steps},{gm},{fz},{apps},{l:.10f}")
PY
}
echo "tag,kind,wall_s,user_s,load1_before,steps,gmres,factorizations,mobility_applications,l" > "$R/runs.csv"
for i in $(seq 1 "$REPS"); do
  [ -n "$BEF" ] && run "before-$i" "$BEF" 2 steady >> "$R/runs.csv"
  run "after-$i" "$A" 2 steady >> "$R/runs.csv"
  run "bs32-$i" "$A" 2 bs32 >> "$R/runs.csv"
done
cp "$W/after-1/newton.csv" "$R/after-newton.csv"
[ -n "$BEF" ] && cp "$W/before-1/newton.csv" "$R/before-newton.csv"
echo "tag,instructions" > "$R/callgrind.csv"
cg() { # tag binary kind
  local args
  if [ "$3" = steady ]; then args=(steady -q --eigs 0); else args=(run -q --set time.method=bs32); fi
  RAYON_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file="$W/cg-$1.out" \
    "$2" "${args[@]}" --out "$W/cg-$1" --force "${COMMON[@]}" --threads 1 > "$W/cg-$1.log" 2>&1
  echo "$1,$(grep -m1 '^summary:' "$W/cg-$1.out" | awk '{print $2}')" >> "$R/callgrind.csv"
}
if [ "${CALLGRIND:-1}" != 0 ] && command -v valgrind > /dev/null; then
  [ -n "$BEF" ] && cg before "$BEF" steady
  cg after "$A" steady
  cg bs32 "$A" bs32
fi
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" >> "$R/env.txt"
cat "$R/env.txt" "$R/runs.csv" "$R/callgrind.csv"
