#!/usr/bin/env bash
# Paper Fig. 3 (fig:resp_disc_flip): a disc started in the x-z plane flips into the x-y plane in
# planar extension. Neo-Hookean, Ca = 0.2, K_B = 1e-3, paper mesh (20 rings, 841 nodes), direct sum,
# time-stepped with bs32 (adaptive, the default). The exact x-z plane is invariant under the
# planar flow [x, 0, -z] and the mirror-symmetric mesh, so the start is perturbed: rotated 89 deg
# about x (the normal 1 deg off y, towards z) instead of 90 (xz_tilt1); or rotated exactly 90 deg
# with a random displacement of every node, up to 0.02 l_min = 1e-3 per component (xz_noise:
# it also seeds out-of-plane wrinkles).
# From the repository root:  bash validation/flip/run.sh
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/flip}
R=validation/flip/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M"
cases=(
  "xz_tilt1|--set init.rotate=[89,0,0]"
  "xz_noise|--set init.rotate=[90,0,0] --set init.noise=0.02"
)
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then continue; fi
  # shellcheck disable=SC2086
  $T $B run --set ca=0.2 --set kb=1e-3 --set sheet.resolution=20 --set time.method=bs32 \
    --set stop.t_max=40 --set output.every=0.05 --set output.frames_every=0.5 $args \
    --threads 1 --force --out "$W/$name" > "$W/$name.txt" 2>&1 || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/manifest.json" "$W/$name.txt" "$R/$name/" || true
done
# the noisy start was still unfolding at t = 40: continue it to t = 100 (same folder, --resume;
# if the binary refuses a changed stop.t_max on --resume, a fresh run from its final state)
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" xz_noise_cont "* ]]; then
  cp "$W/xz_noise/observables.csv" "$W/xz_noise_t40_observables.csv"
  if ! $T $B run --resume --out "$W/xz_noise" --set stop.t_max=100 --threads 1 > "$W/xz_noise_cont.txt" 2>&1; then
    echo "resume refused, see $W/xz_noise_cont.txt" >&2
  fi
  cp "$W/xz_noise/manifest.json" "$R/xz_noise/"; cp "$W/xz_noise_cont.txt" "$R/xz_noise/"
fi
# the flat steady state at the same Ca from rest in the x-y plane (Newton), for the end state
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" steady_ca0.2 "* ]]; then
  $T $B steady --set ca=0.2 --set sheet.resolution=20 --threads 1 --force --out "$W/steady_ca0.2" > "$W/steady_ca0.2.txt" 2>&1
  mkdir -p "$R/steady_ca0.2"
  cp "$W/steady_ca0.2/manifest.json" "$W/steady_ca0.2.txt" "$R/steady_ca0.2/"
fi
WORK="$W" python3 validation/flip/postprocess.py
