#!/usr/bin/env bash
# A neo-Hookean square at Ca = 0.1 in planar extension turns a diagonal to the x axis.
# From the repository root: validation/square-orientation/run.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
LAMINA="${LAMINA:-${CARGO_TARGET_DIR:-target}/release/lamina}"
"$LAMINA" run "$here/scenes/nh_square_planar.toml" --out "$here/runs/square_ca0.1_rot10" --threads 1
python3 "$here/postprocess.py"
