#!/usr/bin/env bash
# Critical capillary number of a neo-Hookean disc in planar extension (paper: Ca_c = 0.34).
# Usage: validation/critical-ca/run.sh [CA ...]   (default: the runs reported, 0.32 0.33 0.34 0.345 0.35 0.36), from the repository root.
# Each run: runs/ca_<CA>/ (observables.csv, manifest.json, frames); then postprocess.py.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
LAMINA="${LAMINA:-${CARGO_TARGET_DIR:-target}/release/lamina}"
cas=("$@"); [ ${#cas[@]} -eq 0 ] && cas=(0.32 0.33 0.34 0.345 0.35 0.36)
for ca in "${cas[@]}"; do
  "$LAMINA" run "$here/scenes/nh_disc_planar.toml" --out "$here/runs/ca_$ca" --threads 1 --set ca="$ca"
done
python3 "$here/postprocess.py"
