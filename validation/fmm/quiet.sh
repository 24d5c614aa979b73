#!/usr/bin/env bash
# The FMM's 1e5 / 1e6 table (Oseen, unit-disc points, 2 threads, tolerances 1e-6 and 1e-9, best of
# 3 repeated evaluations) for a quiet machine: about 2 minutes per binary on the 2-core AMD EPYC VM.
# Usage, from the repository root:
#   validation/fmm/quiet.sh OUTDIR [LAMINA [LAMINA_B]]
# LAMINA defaults to target/release/lamina (built first when it is the default). With LAMINA_B
# the two binaries alternate per size (A 1e5, B 1e5, A 1e6, B 1e6), so their ratio is measured
# in one run. Writes OUTDIR/{a,b}_{1e5,1e6}.{csv,log} (the logs hold the `passes:` lines and
# `/usr/bin/time -v`) and OUTDIR/machine.txt (CPU, load average and the core clock before each
# process: the clock of this VM moved between 2.35 and 3.19 GHz from one session to the next, so a
# ratio between two processes means something only with their clocks beside it; `clock.c`, a chain
# of dependent integer adds, 1 cycle each on Zen 3, needs `cc`).
set -euo pipefail
cd "$(dirname "$0")/../.."
out="${1:?usage: validation/fmm/quiet.sh OUTDIR [LAMINA [LAMINA_B]]}"
a="${2:-}"
if [[ -z "$a" ]]; then
  cargo build --release --quiet --bin lamina
  a=target/release/lamina
fi
b="${3:-}"
mkdir -p "$out"
clk="$(mktemp -d)/clock"
cc -O1 -o "$clk" validation/fmm/clock.c 2>/dev/null || clk=""
{ grep -m1 'model name' /proc/cpuinfo; nproc; } > "$out/machine.txt"
run() { # tag binary size repeat
  echo "$1 $3: load $(cat /proc/loadavg); clock ${clk:+$("$clk")}" >> "$out/machine.txt"
  /usr/bin/time -v "$2" bench fmm --threads 2 --sizes "$3" --tols 1e-6,1e-9 --repeat "$4" \
    --fmm-cache off --out "$out/$1_$3.csv" > "$out/$1_$3.log" 2>&1
  grep -E "^n |passes" "$out/$1_$3.log"
}
for n in 100000 1000000; do
  run a "$a" "$n" 3
  if [[ -n "$b" ]]; then run b "$b" "$n" 3; fi
done
echo "done: $out"
