#!/usr/bin/env bash
# The paper's model validation (disc, Ca = 0.01, biaxial extension) at several resolutions,
# plus the rigid-limit solves that need no simulator. From the repository root:
#   validation/model-validation/run.sh [RINGS ...]     (default 10 20 28 40)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
LAMINA="${LAMINA:-${CARGO_TARGET_DIR:-target}/release/lamina}"
rings=("$@"); [ ${#rings[@]} -eq 0 ] && rings=(10 20 28 40)
python3 "$here/analytic.py"            # checks of the analytic solution (asserts)
python3 "$here/stokeslet.py"           # checks of the numpy regularized Stokeslet (asserts)
python3 "$here/rigid_limit.py"         # rigid no-slip solves, 10..40 rings
for n in "${rings[@]}"; do
  "$LAMINA" run "$here/scenes/disc_biaxial_ca0.01.toml" --out "$here/runs/rings_$n" --threads 1 \
    --set sheet.resolution="$n"
done
python3 "$here/postprocess.py"         # elastic runs vs analytic (writes elastic_*.csv)
python3 "$here/plot.py"
