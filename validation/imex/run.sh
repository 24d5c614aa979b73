#!/usr/bin/env bash
# The stiffly stable stepper against bs32 on issue 9's tilted disc: planar extension, Ca = 0.3,
# init.rotate = [30, 15, 0] (the sheet leaves its plane, so bending acts), t = 0..3, rtol 1e-6.
# Usage: bash validation/imex/run.sh [RINGS...]   (default: 20 28 40)
# Writes results/<method>-<rings>/ run folders and results/summary.csv.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet
L=target/release/lamina
R=validation/imex/results
mkdir -p "$R"
rings=("${@:-20 28 40}")
for n in ${rings[@]}; do
  for m in imex bs32; do
    # bs32 at 40 rings and above takes thousands of steps; opt in with BS32_ALL=1
    if [[ $m == bs32 && $n -gt 28 && -z "${BS32_ALL:-}" ]]; then continue; fi
    backend=direct
    if [[ $n -ge 80 ]]; then backend=fmm; fi
    $L run --out "$R/$m-$n" --force --set time.method=$m --set init.rotate=[30,15,0] \
      --set ca=0.3 --set stop.t_max=3 --set sheet.resolution=$n --set hydro.backend=$backend \
      --set output.every=0.25 --set output.frames_every=3 >/dev/null
  done
done
python3 validation/imex/summarize.py "$R" > "$R/summary.csv"
cat "$R/summary.csv"
