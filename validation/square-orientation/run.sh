#!/usr/bin/env bash
# A neo-Hookean square at Ca = 0.1 in planar extension turns a diagonal to the x axis.
# From the repository root: validation/square-orientation/run.sh
# The reported result is these two runs: the first (lamina 7b2fd0a, no centroid recentring)
# stopped at t = 42.6 on the unstable x drift of the centroid; the second continues from its
# final state. With recentring (flow.recenter, on by default since 1c8310c) a single run with
# --set stop.t_max=75 does the same.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
LAMINA="${LAMINA:-${CARGO_TARGET_DIR:-target}/release/lamina}"
"$LAMINA" run "$here/scenes/nh_square_planar.toml" --out "$here/runs/square_ca0.1_rot10" --threads 1 || true
"$LAMINA" run "$here/scenes/nh_square_planar.toml" --out "$here/runs/square_ca0.1_rot10_cont" --threads 1 \
  --set init.from="$here/runs/square_ca0.1_rot10" --set 'init.rotate=[0.0,0.0,0.0]' --set stop.t_max=30
python3 "$here/postprocess.py"
