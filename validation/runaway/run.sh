#!/usr/bin/env bash
# Issue 10, "the unbounded criterion": continue a run past the critical point to l > 40, to show
# that the runaway is real (l keeps growing; no stretched steady state at this Ca).
# Neo-Hookean disc, paper mesh (20 rings), planar extension, Ca = 0.40 > Ca_c = 0.34, a perturbed
# start (init.noise) so that it is not confined to an invariant subspace.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet
L=target/release/lamina
R=validation/runaway/results
mkdir -p "$R"
$L run --out "$R/nh-ca0.40" --force --set ca=0.40 --set sheet.resolution=20 --set init.noise=0.01 \
  --set stop.max_stretch=25 --set stop.t_max=200 --set output.every=0.5 --set output.frames_every=0 \
  --set output.checkpoint_every=10 | tail -3
rm -f "$R/nh-ca0.40/checkpoint.json"
