#!/usr/bin/env bash
# The node-speed growth check on the case that motivated it (validation/fine-mesh): a 100-ring
# disc (20201 nodes), tilted, rk4 at dt = 1e-4, which lets a mesh-scale mode grow; and the default
# rk4 step on the same mesh (capped at the stiffest mode's stability limit).
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet
L=target/release/lamina
R=validation/imex/results
mkdir -p "$R"
S=validation/fine-mesh/scenes/disc_fine.toml
$L run "$S" --out "$R/rk4-100-dt1e-4" --force --set time.dt=1e-4 --set stop.t_max=0.003 2>&1 | tail -3 || true
$L run --out "$R/rk4-100-default" --force --set time.method=rk4 --set sheet.resolution=100 --set init.rotate=[30,15,0] --set ca=0.3 --set stop.t_max=0.003 --set output.every=0.0003 2>&1 | grep -i "warning\|t =" | tail -3 || true
