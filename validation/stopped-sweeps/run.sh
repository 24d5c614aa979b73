#!/usr/bin/env bash
# Issue 24 item 1 and 18, end to end, with the release binary.
#
# Part 1 (kill-and-rerun): the campaign's recipe that left 3 of 4 manifests `finished` over
# short observables.csv files. A 2 x 2 sweep (6-ring disc, stop.t_max = 300, stop.steady_tol = 0,
# output.checkpoint_every = 5, --jobs 2) is started, killed at a random moment (SIGKILL of the
# sweep, or SIGTERM), and rerun (the documented resume), ROUNDS times; then run to the end.
# Every case must end `finished` with its last observables row at t = 300, and a rerun must
# skip all of them.
#
# Part 2 (hysteresis with a runaway top): the README's protocol on a neo-Hookean disc whose top
# value is past the critical point (no stretched steady state there, so the top case ends
# `unbounded`): --grid ca=0.26:0.36:0.02 --grid c=0,2e-5 --hysteresis ca, 10 rings. Both down
# chains must run to the end.
#
# From the repository root after `cargo build --release`:  validation/stopped-sweeps/run.sh
# Run folders go to runs/ (not committed); results/ gets the logs and summaries.
set -uo pipefail
cd "$(dirname "$0")"
LAMINA=${LAMINA:-../../target/release/lamina}
LAMINA=$(realpath "$LAMINA")
ROUNDS=${ROUNDS:-5}
rm -rf runs results && mkdir -p runs results

ARGS=(--set sheet.resolution=6 --set stop.t_max=300 --set stop.steady_tol=0 --set output.checkpoint_every=5
      --set output.frames_every=50 --grid ca=0.2,0.25 --grid c=0,2e-5 --out runs/kill --jobs 2 --threads 1)
{
echo "# part 1: $ROUNDS kill-and-rerun rounds"
for r in $(seq 1 "$ROUNDS"); do
  "$LAMINA" sweep "${ARGS[@]}" > runs/round$r.log 2>&1 &
  pid=$!
  sleep "$(awk -v s="$RANDOM" 'BEGIN { srand(s); printf "%.2f", 1 + 4 * rand() }')"
  if (( r % 2 )); then sig=KILL; else sig=TERM; fi
  kill -"$sig" "$pid" 2>/dev/null
  wait "$pid"; rc=$?
  sleep 0.5
  left=$(pgrep -f "runs/kill/" | wc -l)
  echo "round $r: SIG$sig after a random 1-5 s, sweep exit $rc, cases still running afterwards: $left"
done
"$LAMINA" sweep "${ARGS[@]}" > runs/final.log 2>&1; echo "final rerun: exit $?"
bad=0
for d in runs/kill/*/; do
  st=$(python3 -c "import json,sys; m=json.load(open('$d/manifest.json')); print(m['status'], m.get('outcome'))")
  last=$(tail -n 1 "$d/observables.csv" | cut -d, -f1)
  rows=$(($(wc -l < "$d/observables.csv") - 1))
  echo "$(basename "$d"): manifest $st, observables.csv $rows rows, last t = $last"
  python3 -c "import sys; sys.exit(0 if abs(float('$last') - 300) < 1e-9 else 1)" || bad=1
  [[ "$st" == "finished t_max" ]] || bad=1
done
"$LAMINA" sweep "${ARGS[@]}" > runs/again.log 2>&1
echo "rerun of the finished sweep: $(tail -n 1 runs/again.log)"
echo "part 1: $([[ $bad == 0 ]] && echo PASS || echo FAIL)"

echo "# part 2: hysteresis, top case past the critical point"
t0=$(date +%s)
"$LAMINA" sweep --set sheet.resolution=10 --grid ca=0.26:0.36:0.02 --grid c=0,2e-5 --hysteresis ca \
  --out runs/hyst --jobs 2 --threads 1 > runs/hyst.log 2>&1; rc=$?
echo "sweep exit $rc, $(( $(date +%s) - t0 )) s"
tail -n 3 runs/hyst.log
"$LAMINA" collect runs/hyst --out results/hysteresis_table.csv --no-plots 2>&1 | tail -n 12
} 2>&1 | tee results/summary.txt
cp runs/hyst.log results/hysteresis_sweep.log 2>/dev/null
grep -c . results/hysteresis_table.csv >/dev/null 2>&1 || true
