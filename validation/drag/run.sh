#!/usr/bin/env bash
# The rigid-disc drags as a convergence check of the hydrodynamic discretization (issue 28 item 1):
# `lamina bench drag` solves the mobility problem M F = U of a rigid translating disc (dense
# Cholesky, src/model/rigid.rs) on lamina's disc meshes and compares the drag sum F with the exact
# broadside 16 eta a U and edgewise 32/3 eta a U.
#   rule.csv          the scene's blob rule, kappa l_min = 2.1842 (the blob shrinks with the mesh)
#   kfix43.684.csv    kappa fixed at 43.684 (the 20-ring value, the paper mesh's blob)
#   kfix21.842.csv    kappa fixed at 21.842 (the 10-ring value)
# then postprocess.py (fits, observed orders, Richardson values) -> summary.md.
# From the repository root:  bash validation/drag/run.sh
# (LAMINA=path/to/lamina to use a built binary; THREADS, default 1.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
T=${THREADS:-1}
D=validation/drag
T0="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
$T0 $B bench drag --resolutions 10,14,20,28,40,56 --threads "$T" -o $D/rule.csv 2>&1 | tee $D/rule.log
$T0 $B bench drag --resolutions 10,14,20,28,40,56 --kappa 43.684 --threads "$T" -o $D/kfix43.684.csv 2>&1 | tee $D/kfix43.684.log
$T0 $B bench drag --resolutions 10,14,20,28,40 --kappa 21.842 --threads "$T" -o $D/kfix21.842.csv 2>&1 | tee $D/kfix21.842.log
python3 $D/postprocess.py > $D/summary.md
