#!/usr/bin/env bash
# Fine-mesh demonstration (issue 4, item 8): the same 20201-node disc stepped over the same
# interval with the direct sum and with the FMM at two tolerances, two threads each.
# From the repository root:  validation/fine-mesh/run.sh   (then compare.py writes summary.csv)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
LAMINA="${LAMINA:-${CARGO_TARGET_DIR:-target}/release/lamina}"
threads="${THREADS:-2}"
"$LAMINA" run "$here/scenes/disc_fine.toml" --out "$here/runs/direct" --threads "$threads" --set hydro.backend=direct
for tol in 1e-6 1e-3; do
  "$LAMINA" run "$here/scenes/disc_fine.toml" --out "$here/runs/fmm_$tol" --threads "$threads" \
    --set hydro.backend=fmm --set hydro.tol="$tol"
done
python3 "$here/compare.py"
