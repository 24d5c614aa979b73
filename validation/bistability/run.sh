#!/usr/bin/env bash
# Bistability of a Yeoh disc (c = 2e-5) in planar extension at Ca = 0.33 (paper, Fig. 8d).
# From the repository root: validation/bistability/run.sh [prestretch|compact|stretched|post ...]
# (default: all, in that order; prestretch must finish before stretched).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
LAMINA="${LAMINA:-${CARGO_TARGET_DIR:-target}/release/lamina}"
scene="$here/scenes/yeoh_disc_planar.toml"
steps=("$@"); [ ${#steps[@]} -eq 0 ] && steps=(prestretch compact stretched post)
for s in "${steps[@]}"; do
  case "$s" in
    prestretch) "$LAMINA" run "$scene" --out "$here/runs/prestretch_ca0.40" --threads 1 --set ca=0.40 --set stop.t_max=40 ;;
    compact)    "$LAMINA" run "$scene" --out "$here/runs/compact_ca0.33" --threads 1 --set ca=0.33 ;;
    stretched)  "$LAMINA" run "$scene" --out "$here/runs/stretched_ca0.33" --threads 1 --set ca=0.33 \
                  --set init.from="$here/runs/prestretch_ca0.40" --set stop.t_max=40 ;;
    post)       python3 "$here/postprocess.py" ;;
    *) echo "unknown step $s" >&2; exit 2 ;;
  esac
done
