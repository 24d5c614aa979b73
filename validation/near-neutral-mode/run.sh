#!/usr/bin/env bash
# The near-neutral eigenvalue of the neo-Hookean disc at Ca = 0.30 (20 rings,
# planar extension, K_B = 1e-3, direct sum), decided by time stepping: the Newton steady state
# (with its rightmost eigenvalues), a smooth out-of-plane displacement of amplitude 1e-3 added to
# it (perturb.py) plus init.noise = 0.01 l_min on every component, then bs32 (rtol 1e-8: its step
# is stability-limited at 7.66e-3 either way) to t = 250 with the steady stop disabled.
# From the repository root:  bash validation/near-neutral-mode/run.sh
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/near-neutral-mode}
R=validation/near-neutral-mode/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
$T $B steady --set ca=0.30 --set sheet.resolution=20 --eigs 6 --threads 1 --force --out "$W/steady_ca0.30" \
  > "$W/steady_ca0.30.txt" 2>&1
python3 validation/near-neutral-mode/perturb.py "$W/steady_ca0.30" "$W/start_ca0.30_z1e-3" 1e-3
$T $B run --out "$W/ts_ca0.30" --force --threads 1 --set ca=0.30 --set sheet.resolution=20 \
  --set init.from="$W/start_ca0.30_z1e-3" --set init.noise=0.01 --set time.method=bs32 \
  --set time.rtol=1e-8 --set time.atol=1e-11 --set stop.t_max=250 --set stop.steady_tol=0 \
  --set output.every=1 --set output.frames_every=25 --set output.checkpoint_every=25 \
  > "$W/ts_ca0.30.txt" 2> "$W/ts_ca0.30.err"
mkdir -p "$R/steady_ca0.30"
cp "$W/steady_ca0.30/eigenvalues.csv" "$W/steady_ca0.30/manifest.json" "$W/steady_ca0.30.txt" "$R/steady_ca0.30/"
cp "$W/ts_ca0.30/observables.csv" "$W/ts_ca0.30/manifest.json" "$R/"
cp "$W/ts_ca0.30.txt" "$R/ts_ca0.30.txt"
tail -n 1 "$W/ts_ca0.30.err" >> "$R/ts_ca0.30.txt"
# the material-rotation amplitude in the frames (t = 0, 25, ..., 250)
python3 validation/near-neutral-mode/rotation_mode.py "$W/steady_ca0.30/frames/frame_00000.vtp" \
  "$W/steady_ca0.30/checkpoint.json" "$W"/ts_ca0.30/frames/frame_*.vtp > "$R/rotation_mode.csv"
# the rightmost eigenvalue (the material rotation) on other meshes
for r in 10 14 28; do
  $T $B steady --set ca=0.30 --set sheet.resolution=$r --eigs 1 --threads 1 --force --out "$W/steady_eigs1_ca0.30_r$r" \
    > "$W/steady_eigs1_ca0.30_r$r.txt" 2>&1
  mkdir -p "$R/mesh/r$r"
  cp "$W/steady_eigs1_ca0.30_r$r/eigenvalues.csv" "$W/steady_eigs1_ca0.30_r$r/manifest.json" "$R/mesh/r$r/"
  grep -v "step " "$W/steady_eigs1_ca0.30_r$r.txt" > "$R/mesh/r$r/steady.txt"
done
python3 validation/near-neutral-mode/postprocess.py
