#!/usr/bin/env bash
# Modes you can look at (issue 25 item 5): the 16-cell sides-aligned square at Ca = 0.2385
# (289 nodes), every eigenvalue right of -0.05 and its 8 rightmost eigenvectors on the final
# frame, read back by VTK and rendered offscreen (the vtk wheel, validation/requirements.txt).
# From the repository root, after `cargo build --release`.
set -euo pipefail
L=${LAMINA:-target/release/lamina}
D=validation/modes/results
mkdir -p "$D"
"$L" steady --threads 1 --out "$D/square16" --force --set sheet.shape=square --set sheet.resolution=16 \
  --set ca=0.2385 --eigs 8 --modes 8 2>&1 | grep -v '^  step' | tee "$D/square16.log"
python3 validation/vtk-read/check_modes.py steady "$D/square16" 8 | tee "$D/check.txt"
python3 validation/vtk-read/render_mode.py "$D/square16" 0 "$D/square16_mode0.png" 2>/dev/null
python3 validation/vtk-read/render_mode.py "$D/square16" 6 "$D/square16_mode6.png" 2>/dev/null
