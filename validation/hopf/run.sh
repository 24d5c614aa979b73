#!/usr/bin/env bash
# Hopf points (issue 25 item 4): `lamina continue --eigs 6` (every eigenvalue right of -0.05, the
# six rightmost listed) with Hopf detection (lamina::solve::continuation, "Hopf points") where a
# sheet could flap or tumble:
#  shear: simple shear [y, 0, 0], which `lamina steady/continue` refuse (no steady state for a
#    sheet in the x-y plane: it rotates). Its one steady state is the sheet at rest in the
#    flow-vorticity (x-z) plane, where the imposed flow vanishes, at every Ca; its spectrum at
#    several Ca is the ignored test `shear_flow_vorticity_sheet_spectrum` of tests/eigs_dense.rs
#    (Krylov-Schur against the dense decomposition, 6 rings / 6 cells);
#  rect_biaxial: the rectangle in biaxial extension (c = 1e-5, 10 cells), whose stretched
#    symmetric state breaks its mirrors and ends rotating (../biaxial-bistability): the whole
#    S-curve with the spectrum at every point.
# Outputs: results/<case>/{branch.csv,manifest.json,log.txt} (manifest "hopf_points", "stability").
# From the repository root, after `cargo build --release`:  bash validation/hopf/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${LAMINA:-target/release/lamina}
R=validation/hopf/results
mkdir -p "$R"
grep -m1 'model name' /proc/cpuinfo > "$R/cpu.txt"
cases=(
  "rect_biaxial|--from 0.25 --to 0.45 --max-points 80 --set flow.kind=biaxial --set sheet.shape=rectangle --set sheet.resolution=10 --set c=1e-5"
)
if [ -z "${ONLY:-}" ] || [ "$ONLY" = shear ]; then
  cargo test --release --test eigs_dense shear_flow_vorticity_sheet_spectrum -- --ignored --nocapture \
    --test-threads 1 > "$R/shear.txt" 2>&1 || echo "shear failed (see $R/shear.txt)"
fi
for c in "${cases[@]}"; do
  name=${c%%|*}
  args=${c#*|}
  [ -z "${ONLY:-}" ] || [ "$ONLY" = "$name" ] || continue
  out=$R/$name
  # shellcheck disable=SC2086
  /usr/bin/time -f "wall_s=%e maxrss_kb=%M" "$B" continue --param ca $args --eigs 6 --branches 1 --threads 1 \
    --out "$out.run" --force > "$out.log" 2>&1 || echo "$name failed (see $out.log)"
  mkdir -p "$out"
  cp "$out.run/branch.csv" "$out.run/manifest.json" "$out/" 2>/dev/null || true
  mv "$out.log" "$out/log.txt"
  rm -rf "$out.run"
done
python3 validation/hopf/summary.py "$R" | tee "$R/summary.md"
