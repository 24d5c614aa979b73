#!/usr/bin/env bash
# Paper Fig. 13 (fig:resb_all_csh) a and c: the Yeoh disc (c = 1e-4) and rectangle (c = 1e-5) in
# biaxial extensional flow (flow.kind = biaxial), K_B = 1e-3, the paper meshes given explicitly
# (disc 20 rings, 841 nodes; rectangle 16 cells on the short edge, 561 nodes, long edge on x),
# regularized Stokeslet, direct sum. (The square, Fig. 13b, c = 1e-4, is
# ../brinkman-alpha/results/reg_biaxial.)
# Each case: the steady branch l(Ca) by `lamina continue --param ca` from the flat rest state,
# folds located (manifest.json):
#   disc_c1e-4, rect_c1e-5:   no eigenvalues (--eigs 0), the whole S-curve;
#   disc_c1e-4_eigs, rect_c1e-5_eigs: the same branch around the folds with the 2 rightmost in-plane
#     eigenvalues per point (--eigs 2 --eigs-in-plane: the branch is flat, z = 0 exactly, so in-
#     and out-of-plane modes decouple; out-of-plane stability is not computed) and branch
#     switching at any located symmetry-breaking branch point (--branches 2, the default).
# Phase diagrams (Fig. 13 d, f): more fold-only cases (--eigs 0) at c = 0 .. 1e-3 (disc) and
# c = 0 .. 3e-5 (rectangle), bracketing where the two folds merge, and two step-size checks
# (*_fine, --ds-max 0.05) at the first c without folds; postprocess.py tabulates and plots them.
# From the repository root:  bash validation/biaxial-bistability/run.sh   (ONLY="disc_c1e-4" for a subset)
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/biaxial-bistability}
R=validation/biaxial-bistability/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M,load=%P"
S="--set flow.kind=biaxial --threads 1 --force --ds 0.02 --ds-max 0.3"
DISC="--set sheet.shape=disc --set sheet.resolution=20 --set c=1e-4"
RECT="--set sheet.shape=rectangle --set sheet.resolution=16 --set c=1e-5"
cases=(
  "disc_c1e-4|--from 0.3 --to 0.5 --max-points 40 --eigs 0 $DISC"
  "rect_c1e-5|--from 0.25 --to 0.5 --max-points 60 --eigs 0 $RECT"
  "disc_c1e-4_eigs|--from 0.33 --to 0.42 --max-points 30 --eigs 2 --eigs-in-plane $DISC"
  "rect_c1e-5_eigs|--from 0.385 --to 0.40 --max-points 30 --eigs 2 --eigs-in-plane $RECT"
  # phase-diagram points (Fig. 13 d, f) at a second c, folds only, around the folds
  "disc_c3e-4|--from 0.37 --to 0.45 --max-points 30 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=3e-4"
  "rect_c3e-5|--from 0.38 --to 0.41 --max-points 30 --eigs 0 --set sheet.shape=rectangle --set sheet.resolution=16 --set c=3e-5"
  # more phase-diagram points (Fig. 13 d, f), folds only
  "rect_c2e-5|--from 0.38 --to 0.405 --max-points 30 --eigs 0 --set sheet.shape=rectangle --set sheet.resolution=16 --set c=2e-5"
  "disc_c1e-3|--from 0.37 --to 0.45 --max-points 30 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=1e-3"
  "disc_c6e-4|--from 0.37 --to 0.45 --max-points 30 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=6e-4"
  "rect_c5e-6|--from 0.33 --to 0.405 --max-points 40 --eigs 0 --set sheet.shape=rectangle --set sheet.resolution=16 --set c=5e-6"
  "disc_c2e-4|--from 0.34 --to 0.45 --max-points 30 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=2e-4"
  "disc_c5e-5|--from 0.25 --to 0.45 --max-points 40 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=5e-5"
  "disc_c2e-5|--from 0.2 --to 0.45 --max-points 40 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=2e-5"
  "rect_c0|--from 0.2 --to 0.405 --max-points 40 --eigs 0 --set sheet.shape=rectangle --set sheet.resolution=16 --set c=0"
  "disc_c4e-4|--from 0.37 --to 0.45 --max-points 30 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=4e-4"
  "disc_c5e-4|--from 0.37 --to 0.45 --max-points 30 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=5e-4"
  "rect_c1.5e-5|--from 0.38 --to 0.405 --max-points 30 --eigs 0 --set sheet.shape=rectangle --set sheet.resolution=16 --set c=1.5e-5"
  "disc_c5.5e-4|--from 0.37 --to 0.45 --max-points 30 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=5.5e-4"
  "rect_c1.75e-5|--from 0.38 --to 0.405 --max-points 30 --eigs 0 --set sheet.shape=rectangle --set sheet.resolution=16 --set c=1.75e-5"
  "disc_c5.25e-4|--from 0.37 --to 0.45 --max-points 30 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=5.25e-4"
  "rect_c1.875e-5|--from 0.38 --to 0.405 --max-points 30 --eigs 0 --set sheet.shape=rectangle --set sheet.resolution=16 --set c=1.875e-5"
  "disc_c1e-5|--from 0.15 --to 0.45 --max-points 40 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=1e-5"
  "disc_c0|--from 0.1 --to 0.45 --max-points 40 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=0"
)
# shellcheck source=../common/continue_cases.sh
source validation/common/continue_cases.sh
run_continue_cases "${cases[@]}"
# Step-size check of "no fold" just above the end of bistability: the first c without folds,
# again with 6 times smaller largest steps (--ds-max 0.05 instead of 0.3).
S="--set flow.kind=biaxial --threads 1 --force --ds 0.02 --ds-max 0.05"
run_continue_cases \
  "rect_c1.875e-5_fine|--from 0.38 --to 0.401 --max-points 80 --eigs 0 --set sheet.shape=rectangle --set sheet.resolution=16 --set c=1.875e-5" \
  "disc_c5.25e-4_fine|--from 0.37 --to 0.41 --max-points 60 --eigs 0 --set sheet.shape=disc --set sheet.resolution=20 --set c=5.25e-4"
# The stretched rectangle's in-plane instability by time stepping: from the last point of
# rect_c1e-5_eigs (Ca = 0.4061668634, l = 15.545, 2 unstable in-plane eigenvalues 0.258, 0.213)
# with a seeded perturbation (init.noise = 1e-3 l_min), the steady stop off (t = 0..40); then
# continued from its end state (time restarts at 0) to t = 150 with the default stop.
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" rect_biax_perturbed "* ]]; then
  P="--set sheet.shape=rectangle --set sheet.resolution=16 --set c=1e-5 --set flow.kind=biaxial --set ca=0.4061668634 --set time.method=imex --set output.every=0.5 --threads 1 --force"
  # shellcheck disable=SC2086
  $T $B run $P --set init.from="$W/rect_c1e-5_eigs" --set init.noise=1e-3 --set stop.t_max=40 --set stop.steady_tol=1e-12 \
    --set output.frames_every=20 --out "$W/rect_biax_perturbed" > "$W/rect_biax_perturbed.txt" 2>&1
  # shellcheck disable=SC2086
  $T $B run $P --set init.from="$W/rect_biax_perturbed" --set stop.t_max=150 --set output.frames_every=25 \
    --out "$W/rect_biax_perturbed2" > "$W/rect_biax_perturbed2.txt" 2>&1
  for d in rect_biax_perturbed rect_biax_perturbed2; do
    mkdir -p "$R/$d"
    cp "$W/$d/observables.csv" "$W/$d/manifest.json" "$W/$d.txt" "$R/$d/"
  done
fi
python3 validation/biaxial-bistability/postprocess.py
