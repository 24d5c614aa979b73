#!/usr/bin/env bash
# Paper Fig. 10 b and d (fig:resp_rect_csh): the Yeoh rectangle (2 x 1, long edge along x) in
# planar extension at c = 1e-5 (b) and c = 3e-4 (d), K_B = 1e-3, the paper mesh (16 cells on the
# short edge, 561 nodes, given explicitly), regularized Stokeslet, direct sum. As
# ../rectangle-pitchfork (c = 7e-5, Fig. 10c): the steady branch from the flat rest state by
# `lamina continue --param ca` with the 2 rightmost in-plane eigenvalues per point
# (--eigs 2 --eigs-in-plane: the branch is flat, z = 0 exactly; out-of-plane stability is not
# computed, see ../rectangle-pitchfork section 2), folds and the mirror-breaking branch point
# located, and the branch switched onto there followed (--branches 2); --max-points is per branch.
# From the repository root:  bash validation/rectangle-bifurcation/run.sh   (ONLY="c1e-5" for a subset)
# (LAMINA=path/to/lamina to use a built binary; WORK=folder for the full run folders.)
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${LAMINA:-}" ]; then cargo build --release --quiet; fi
B=${LAMINA:-./target/release/lamina}
W=${WORK:-runs/rectangle-bifurcation}
R=validation/rectangle-bifurcation/results
mkdir -p "$W" "$R"
export RAYON_NUM_THREADS=1
T="/usr/bin/time -f wall_s=%e,maxrss_kb=%M,load=%P"
S="--set sheet.shape=rectangle --set sheet.resolution=16 --threads 1 --force"
E="--eigs 2 --eigs-in-plane --branches 2"
# *_noeigs: the symmetric branch alone, folds only (--eigs 0: no stability, no branch points),
# cheap, to place the ranges of the eigenvalue runs
cases=(
  "c1e-5_noeigs|--from 0.18 --to 0.27 --max-points 60 --eigs 0 --set c=1e-5 --ds 0.05 --ds-max 0.3"
  "c3e-4_noeigs|--from 0.18 --to 0.3 --max-points 60 --eigs 0 --set c=3e-4 --ds 0.05 --ds-max 0.3"
  "c1e-5|--from 0.2 --to 0.24 --max-points 25 $E --set c=1e-5 --ds 0.05 --ds-max 0.3"
  "c3e-4|--from 0.2 --to 0.28 --max-points 20 $E --set c=3e-4 --ds 0.05 --ds-max 0.3"
  # c1e-5 stepped over the pitchfork together with the fold (ds up to 0.3): the same branch near
  # the fold with steps up to 0.06, in a narrow range (so that branch 0 ends soon and the branch
  # point is located and switched onto); c3e-4_pitchfork the same around the expected branch
  # point of c = 3e-4 (l ~ 6.4, as at c = 7e-5)
  "c1e-5_pitchfork|--from 0.228 --to 0.2295 --max-points 12 $E --set c=1e-5 --ds 0.02 --ds-max 0.06"
  "c3e-4_pitchfork|--from 0.245 --to 0.262 --max-points 8 $E --set c=3e-4 --ds 0.05 --ds-max 0.1"
  # c1e-5's own first 8 points again (same steps), with the branch point detection added after it:
  # a real eigenvalue crossing besides the fold's own in the step that holds the fold (no switch)
  "c1e-5_foldstep|--from 0.2 --to 0.24 --max-points 8 --eigs 2 --eigs-in-plane --branches 1 --set c=1e-5 --ds 0.05 --ds-max 0.3"
  # c1e-5_pitchfork's tilted branch left its range [0.228, 0.2295] after 3 points, and a lower
  # --from would bound the symmetric branch too (the range bounds every branch, and the middle
  # branch runs down to Ca_{s,s} = 0.2165 at l = 13 and beyond: hours). So the tilted branch is
  # followed as a branch of its own: from c1e-5_pitchfork's last point (its checkpoint, the third
  # tilted point, at its exact Ca) towards lower Ca, through the tilted fold Ca_{s,a} and onto
  # the stable tilted branch, which rises again (it ends at --max-points or back above the start)
  "c1e-5_tilted|--from 0.2278146806966921 --to 0.19 --max-points 20 --eigs 2 --eigs-in-plane --branches 1 --set c=1e-5 --ds 0.05 --ds-max 0.3 --set init.from=$W/c1e-5_pitchfork"
  # c = 7e-5 (../rectangle-pitchfork): a second in-plane eigenvalue crosses zero in the branch
  # point's interval (0.034 at Ca = 0.2364, l = 6.87), not located there. The same branch in a
  # narrow range around it with steps up to ds = 0.03 (l about 0.1 apart), both crossings located
  # and switched onto (--branches 3: the first point of each new branch shows which mirror it
  # breaks; the narrow range ends them soon)
  "c7e-5_bp2|--from 0.2342 --to 0.2370 --max-points 12 --eigs 2 --eigs-in-plane --branches 3 --set c=7e-5 --ds 0.02 --ds-max 0.03"
  # Fig. 10e, one more c: c = 3e-5, the symmetric branch without eigenvalues first (is there
  # still a fold? where is l ~ 6.4-6.5, the branch point's extent at the other c?)
  "c3e-5_noeigs|--from 0.18 --to 0.3 --max-points 60 --eigs 0 --set c=3e-5 --ds 0.05 --ds-max 0.3"
  # c3e-5_noeigs: still an S-curve, narrow (folds at Ca = 0.23133, l = 6.85, and 0.23084, l = 8.55).
  # The branch points expected at l ~ 6.4-6.8 lie on the compact branch near its fold or on the
  # middle branch: start on the compact branch at Ca = 0.2309 (above the lower fold, so that the
  # middle branch ends at 0.2309 before it turns) with steps up to ds = 0.06; the first branch
  # point switched onto (--branches 2), then its branch followed past its fold by c3e-5_tilted
  "c3e-5_pitchfork|--from 0.2309 --to 0.2316 --max-points 16 $E --set c=3e-5 --ds 0.02 --ds-max 0.06"
  # as c1e-5_tilted: c3e-5_pitchfork's tilted branch from its last point (its exact Ca)
  "c3e-5_tilted|--from 0.2305180862193036 --to 0.19 --max-points 20 --eigs 2 --eigs-in-plane --branches 1 --set c=3e-5 --ds 0.05 --ds-max 0.3 --set init.from=$W/c3e-5_pitchfork"
  # and c = 5e-5, between 3e-5 (an S-curve) and 7e-5 (monotone): does the symmetric fold survive?
  "c5e-5_noeigs|--from 0.18 --to 0.3 --max-points 60 --eigs 0 --set c=5e-5 --ds 0.05 --ds-max 0.3"
  # c5e-5_noeigs: monotone (no fold at these steps); l = 6.39 at Ca = 0.2331. The branch point
  # and the tilted fold as at c = 3e-5: a narrow range around l ~ 6.2-6.9, then c5e-5_tilted
  "c5e-5_pitchfork|--from 0.2325 --to 0.2342 --max-points 12 $E --set c=5e-5 --ds 0.02 --ds-max 0.06"
  "c5e-5_tilted|--from 0.23244027964268393 --to 0.19 --max-points 20 --eigs 2 --eigs-in-plane --branches 1 --set c=5e-5 --ds 0.05 --ds-max 0.3 --set init.from=$W/c5e-5_pitchfork"
  # c = 1.5e-4, between 7e-5 and 3e-4: the symmetric branch without eigenvalues first
  "c1.5e-4_noeigs|--from 0.18 --to 0.3 --max-points 60 --eigs 0 --set c=1.5e-4 --ds 0.05 --ds-max 0.3"
  # c1.5e-4_noeigs: monotone, l = 6.46 at Ca = 0.2422. As at c = 3e-4 the tilted fold is expected
  # close below the branch point, so one run: from Ca = 0.232 (l ~ 5.3, below it) to 0.246
  # (l ~ 6.9), steps up to ds = 0.06, the tilted branch bounded by the same range
  "c1.5e-4|--from 0.232 --to 0.246 --max-points 16 $E --set c=1.5e-4 --ds 0.02 --ds-max 0.06"
  # c3e-5_pitchfork: at its fold (l = 6.848) the two rightmost in-plane eigenvalues are already
  # both positive (0.085, 0.031), one more than after its branch point (l = 6.465): a second
  # crossing between l = 6.69 and the fold fell into the step that holds the fold and was not
  # flagged. The same branch from Ca = 0.2313 (l ~ 6.65, past the first branch point) round the
  # fold with steps up to ds = 0.02 (l about 0.07 apart), the crossing located and switched onto
  # (run first as c3e-5_bp2_eigs2 with 2 eigenvalues: the crossing, -0.0079 -> +0.0009 between
  # l = 6.678 and 6.727, was flagged but "no eigenvalue crossing located"; the third eigenvalue,
  # the fold's (-0.012 -> -0.005 there), is next to it. Again with 3 eigenvalues.)
  "c3e-5_bp2_eigs2|--from 0.2313 --to 0.23136 --max-points 14 $E --set c=3e-5 --ds 0.01 --ds-max 0.02"
  "c3e-5_bp2|--from 0.2313 --to 0.23136 --max-points 14 --eigs 3 --eigs-in-plane --branches 2 --set c=3e-5 --ds 0.01 --ds-max 0.02"
)
# shellcheck source=../common/continue_cases.sh
source validation/common/continue_cases.sh
run_continue_cases "${cases[@]}"

# Out-of-plane stability of the flat branches (2026-12-17; results in results/oop/). Every case
# above computes in-plane eigenvalues only. On a flat state (z = 0 exactly) in- and out-of-plane
# displacements are invariant subspaces of the Jacobian, so the full spectrum (no --eigs-in-plane)
# is their union; each eigenvalue's out-of-plane share (`out_of_plane` in eigenvalues.csv, `eigK_oop`
# in branch.csv) says which it is (0 or 1 to round-off). These cases read the final checkpoint of
# an earlier case in $W (init.from) at its final Ca (read from its manifest.json, all digits), so
# they need it run first: c1e-5_tilted (so c1e-5_pitchfork), c3e-4. (c1e-5_tilted was run for
# this by hand, its case's arguments with --from the last Ca of c1e-5_pitchfork run again with
# main ab90e34's binary, 0.2278146807341827, from $W/c1e-5_pitchfork: see README.)
R=validation/rectangle-bifurcation/results/oop
mkdir -p "$R"
lastca() { python3 -c 'import json,sys; print(repr(json.load(open(sys.argv[1]))["scene"]["ca"]))' "$W/$1/manifest.json"; }
# `lamina steady --eigs N` from case $2's last point at its Ca (c = $3): Newton (already converged
# there: 0-2 steps), then the N rightmost eigenvalues of the full spectrum
# (or, with $5, at Ca = $5: Newton from that point to the state of the same branch there)
run_steady_case() {
  local name=$1 from=$2 c=$3 n=$4 ca=${5:-}
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then return 0; fi
  [ -n "$ca" ] || ca=$(lastca "$from") || { echo "$name: no $W/$from/manifest.json" >&2; return 0; }
  # shellcheck disable=SC2086
  $T $B steady --eigs "$n" --set ca="$ca" --set c="$c" --set init.from="$W/$from" $S --out "$W/$name" \
    > "$W/$name.txt" 2> "$W/$name.log" || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/eigenvalues.csv" "$W/$name/manifest.json" "$W/$name/observables.csv" "$W/$name.txt" "$W/$name.log" "$R/$name/" || true
}
# c = 1e-5: the last point of c1e-5_tilted (stable tilted stretched state, in-plane -0.531)
run_steady_case steady_c1e-5_tilted c1e-5_tilted 1e-5 4
# c = 3e-4: the last point of the full-range run c3e-4 (its branch 1, the tilted branch past its
# fold). Not c3e-4_pitchfork: run again with the binary of main ab90e34, its first Newton solve
# (at Ca = 0.245 from the flat rest state) reached another flat symmetric state (l = 5.771, 2
# unstable in-plane eigenvalues; the 2026-12-16 run: l = 5.838, stable), and that branch has no
# branch point in the range (results/oop/c3e-4_pitchfork_s9)
run_steady_case steady_c3e-4_tilted c3e-4 3e-4 4
oop=()
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" c1e-5_tilted_oop "* ]]; then
  # the stable tilted branch at c = 1e-5 back down towards its fold, 3 eigenvalues of the full
  # spectrum per point (no --eigs-in-plane; --branches 1: a crossing is located, not switched onto)
  # (run first with --ds 0.05 --max-points 4 as c1e-5_tilted_oop_short: l 19.39 -> 18.47 only)
  oop+=("c1e-5_tilted_oop|--from $(lastca c1e-5_tilted) --to 0.19 --max-points 6 --eigs 3 --branches 1 --set c=1e-5 --ds 0.3 --ds-max 0.3 --set init.from=$W/c1e-5_tilted")
fi
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" c1e-5_tilted_oop_short "* ]]; then
  oop+=("c1e-5_tilted_oop_short|--from $(lastca c1e-5_tilted) --to 0.19 --max-points 4 --eigs 3 --branches 1 --set c=1e-5 --ds 0.05 --ds-max 0.3 --set init.from=$W/c1e-5_tilted")
fi
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" c3e-4_tilted_oop "* ]]; then
  # the same at c = 3e-4: c3e-4's tilted branch from its last point (Ca = 0.2807) back down
  # towards its fold (Ca_{s,a} = 0.2518), 3 eigenvalues of the full spectrum per point
  oop+=("c3e-4_tilted_oop|--from $(lastca c3e-4) --to 0.25 --max-points 6 --eigs 3 --branches 1 --set c=3e-4 --ds 0.3 --ds-max 0.3 --set init.from=$W/c3e-4")
fi
# (c3e-4_tilted_oop: its third point, with ds = 0.3 across the tilted fold's neighbourhood, landed
# on the symmetric branch, Ca = 0.2462, l = 5.92, mirror_y 9e-15; stopped there.) A point of the
# tilted branch nearer its fold instead: c3e-4's tilted branch from its last point down in small
# steps without eigenvalues (it ends at the first point below Ca = 0.254, l ~ 7), then its
# eigenvalues by steady_c3e-4_tilted_near_fold
if [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" c3e-4_tilted_down "* ]]; then
  oop+=("c3e-4_tilted_down|--from $(lastca c3e-4) --to 0.254 --max-points 40 --eigs 0 --branches 1 --set c=3e-4 --ds 0.1 --ds-max 0.1 --set init.from=$W/c3e-4")
fi
# the symmetric branch at c = 1e-5 without eigenvalues, to a point of the compact branch
# (c1e-5_compact: it leaves [0.18, 0.222] on the compact branch at Ca = 0.2274, l = 5.40, below
# Ca_c = 0.2292; meant to reach the stretched branch, run first under the name c1e-5_stretched,
# as was its steady case) and up the compact branch, down the middle one and up the stretched one
# (c1e-5_stretched: --to above Ca_c, so that it leaves the range on the stretched branch)
oop+=("c1e-5_compact|--from 0.18 --to 0.222 --max-points 60 --eigs 0 --set c=1e-5 --ds 0.05 --ds-max 0.3")
oop+=("c1e-5_stretched|--from 0.18 --to 0.2295 --max-points 60 --eigs 0 --set c=1e-5 --ds 0.05 --ds-max 0.3")
run_continue_cases "${oop[@]}"
run_steady_case steady_c1e-5_compact c1e-5_compact 1e-5 4
run_steady_case steady_c3e-4_tilted_near_fold c3e-4_tilted_down 3e-4 4
run_steady_case steady_c1e-5_stretched c1e-5_stretched 1e-5 4
# steady_c1e-5_stretched (Ca = 0.2303, l = 17.87) stopped with "the first shift-invert solve did
# not converge" (GMRES at the shift 0.05, full spectrum); the same branch at a lower Ca instead
run_steady_case steady_c1e-5_stretched_b c1e-5_stretched 1e-5 4 0.2243
# the same, without the preconditioner's coarse-mesh correction (LAMINA_COARSE=off; the
# eigenvalues are those of the same Jacobian, only the inner GMRES solves are preconditioned
# differently)
export LAMINA_COARSE=off
run_steady_case steady_c1e-5_stretched_nocoarse c1e-5_stretched 1e-5 4
unset LAMINA_COARSE
# time stepping from two of the steady states above with a seeded perturbation (init.noise = 1e-4
# l_min, in all three components, as ../rectangle-pitchfork's oop_* runs): lz grows at the
# rightmost out-of-plane eigenvalue where that is positive, decays where not
run_noise_case() {
  local name=$1 from=$2 c=$3 tmax=$4 every=${5:-0.25} method=${6:-} ca
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then return 0; fi
  ca=$(lastca "$from") || { echo "$name: no $W/$from/manifest.json" >&2; return 0; }
  # shellcheck disable=SC2086
  $T $B run $S ${method:+--set time.method=$method} --set ca="$ca" --set c="$c" --set init.from="$W/$from" --set init.noise=1e-4 \
    --set stop.t_max="$tmax" --set stop.steady_tol=1e-12 --set output.every="$every" --out "$W/$name" \
    > "$W/$name.txt" 2> "$W/$name.log" || echo "$name failed" >&2
  mkdir -p "$R/$name"
  cp "$W/$name/observables.csv" "$W/$name/manifest.json" "$W/$name.txt" "$W/$name.log" "$R/$name/" || true
}
run_noise_case noise_c3e-4_tilted steady_c3e-4_tilted 3e-4 4
run_noise_case noise_c1e-5_tilted steady_c1e-5_tilted 1e-5 6
run_noise_case noise_c1e-5_compact steady_c1e-5_compact 1e-5 2
# noise_c1e-5_tilted: lz neither grows nor decays but oscillates (period about 2 in lz, at the
# amplitude of the seed): finer output to resolve it, and more eigenvalues of the full spectrum
# (the shift-invert selection ranks stable eigenvalues by their distance from the shift 0.05, so a
# pair near the imaginary axis with a large imaginary part ranks behind -0.53 ... -1.22)
run_noise_case noise_c1e-5_tilted_fine steady_c1e-5_tilted 1e-5 2 0.02
run_steady_case steady_c1e-5_tilted_eigs8 c1e-5_tilted 1e-5 8
# noise_c1e-5_tilted_fine: lz alternates from one output to the next (0.02 apart, about 20 bs32
# steps): an oscillation faster than the outputs, at the seed's amplitude, not a slow mode. The
# same with the implicit-explicit stepper (time.method = imex, as ../rectangle-pitchfork's
# transient_imex)
run_noise_case noise_c1e-5_tilted_imex steady_c1e-5_tilted 1e-5 6 0.25 imex

# Part 3 (2026-12-17, session 10; results in results/oop/; binary of main at session 10,
# /work/bin/lamina-s10a). Needs the 2026-12-16 run folders of c3e-4_pitchfork and
# c1e-5_pitchfork and of c1e-5 (with their frames/: one frame per continuation point, in
# branch.csv's order) in $OLD (there: /work/runs-paper/rectp_<case>).
OLD=${OLD:-/work/runs-paper}
R=validation/rectangle-bifurcation/results/oop
# ckpt_from_frame RUN I OUT: a folder OUT that init.from reads, its checkpoint.json the node
# positions of RUN/frames/frame_<I>.vtp (continuation point I of RUN), RUN's checkpoint otherwise
ckpt_from_frame() {
  python3 - "$@" <<'PY'
import json, os, re, shutil, sys
run, i, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
txt = open(os.path.join(run, "frames", "frame_%05d.vtp" % i)).read()
v = [float(s) for s in re.search(r'<Points>\s*<DataArray[^>]*>(.*?)</DataArray>', txt, re.S).group(1).split()]
ck = json.load(open(os.path.join(run, "checkpoint.json")))
assert len(v) == 3 * len(ck["x"])
ck["x"] = [v[k:k + 3] for k in range(0, len(v), 3)]
os.makedirs(out, exist_ok=True)
json.dump(ck, open(os.path.join(out, "checkpoint.json"), "w"))
shutil.copy(os.path.join(run, "scene.toml"), os.path.join(out, "scene.toml"))
PY
}
# ckpt_inplane_noise BASE OUT AMP: BASE's final state plus uniform random noise of amplitude
# AMP * l_min (l_min = 1/16) in x and y only (z untouched: a flat state stays exactly flat, and
# both mirrors are broken), Python's random.Random(1)
ckpt_inplane_noise() {
  python3 - "$@" <<'PY'
import json, os, random, shutil, sys
base, out, amp = sys.argv[1], sys.argv[2], float(sys.argv[3])
ck = json.load(open(os.path.join(base, "checkpoint.json")))
rng = random.Random(1)
for p in ck["x"]:
    p[0] += amp / 16 * (2 * rng.random() - 1); p[1] += amp / 16 * (2 * rng.random() - 1)
os.makedirs(out, exist_ok=True)
json.dump(ck, open(os.path.join(out, "checkpoint.json"), "w"))
shutil.copy(os.path.join(base, "scene.toml"), os.path.join(out, "scene.toml"))
PY
}
ca_of_row() { python3 -c 'import csv,sys; print(list(csv.DictReader(open(sys.argv[1])))[int(sys.argv[2])]["param"])' "$1/branch.csv" "$2"; }
# keep() NAME: the thinned copy of run folder $W/NAME in results/oop/NAME (no checkpoint, no frames)
keep() {
  mkdir -p "$R/$1"
  for f in branch.csv branch.svg eigenvalues.csv newton.csv observables.csv manifest.json; do
    [ -f "$W/$1/$f" ] && cp "$W/$1/$f" "$R/$1/"
  done
  cp "$W/$1.txt" "$W/$1.log" "$R/$1/" || true
}
part3() { [ -z "${ONLY:-}" ] || [[ " $ONLY " == *" $1 "* ]]; }
# --- Task: the two flat symmetric states at c = 3e-4, Ca = 0.245 ---
# A: point 0 of the 2026-12-16 c3e-4_pitchfork (l = 5.8384), Newton at its Ca (0 steps expected)
if part3 s10_A_c3e-4_ca0.245; then
  ckpt_from_frame "$OLD/rectp_c3e-4_pitchfork" 0 "$W/ckpt_c3e-4_pitchfork_s8_p0"
  $T $B steady --set ca=0.245 --set c=3e-4 --set init.from="$W/ckpt_c3e-4_pitchfork_s8_p0" $S --out "$W/s10_A_c3e-4_ca0.245" \
    > "$W/s10_A_c3e-4_ca0.245.txt" 2> "$W/s10_A_c3e-4_ca0.245.log" || echo "lamina failed" >&2; keep s10_A_c3e-4_ca0.245
fi
# B: Newton from the flat rest state (default --dt0 0.3), and with --dt0 0.1 and 1
if part3 s10_rest_c3e-4_ca0.245; then
  $T $B steady --set ca=0.245 --set c=3e-4 $S --out "$W/s10_rest_c3e-4_ca0.245" \
    > "$W/s10_rest_c3e-4_ca0.245.txt" 2> "$W/s10_rest_c3e-4_ca0.245.log" || echo "lamina failed" >&2; keep s10_rest_c3e-4_ca0.245
fi
for d in 0.1 1; do
  n=s10_rest_c3e-4_ca0.245_dt0_$d
  if part3 $n; then
    $T $B steady --dt0 $d --set ca=0.245 --set c=3e-4 $S --out "$W/$n" > "$W/$n.txt" 2> "$W/$n.log" || echo "lamina failed" >&2; keep $n
  fi
done
# the in-plane eigenvalues at A and B (continue, one point: 4, and 8 at B)
eig_ip() {  # eig_ip NAME FROM N
  part3 "$1" || return 0
  $T $B continue --param ca --from 0.245 --to 0.2451 --max-points 1 --eigs "$3" --eigs-in-plane --branches 1 --set c=3e-4 \
    --ds 0.05 --ds-max 0.1 --set init.from="$W/$2" $S --out "$W/$1" > "$W/$1.txt" 2> "$W/$1.log" || echo "lamina failed" >&2; keep "$1"
}
eig_ip eigip_c3e-4_A ckpt_c3e-4_pitchfork_s8_p0 4
eig_ip eigip_c3e-4_B s10_rest_c3e-4_ca0.245 4
eig_ip eigip8_c3e-4_B s10_rest_c3e-4_ca0.245 8
# perturbed starts: Newton from A and from B with init.noise = 1e-4 l_min (all three components)
for s in A:s10_A_c3e-4_ca0.245 B:s10_rest_c3e-4_ca0.245; do
  n=steady_c3e-4_${s%%:*}_noise
  if part3 $n; then
    $T $B steady --set ca=0.245 --set c=3e-4 --set init.from="$W/${s#*:}" --set init.noise=1e-4 $S --out "$W/$n" \
      > "$W/$n.txt" 2> "$W/$n.log" || echo "lamina failed" >&2; keep $n
  fi
done
# time stepping (imex) from B and from A with an in-plane perturbation (1e-2 l_min in x, y):
# the states stay flat, the mirrors are broken
for s in B:s10_rest_c3e-4_ca0.245:60 A:s10_A_c3e-4_ca0.245:30; do
  IFS=: read -r k from tmax <<< "$s"; n=ipnoise_c3e-4_$k
  if part3 $n; then
    ckpt_inplane_noise "$W/$from" "$W/ckpt_${k}_ipnoise" 1e-2
    $T $B run --set time.method=imex --set ca=0.245 --set c=3e-4 --set init.from="$W/ckpt_${k}_ipnoise" --set stop.t_max=$tmax \
      --set stop.steady_tol=1e-12 --set output.every=0.5 $S --out "$W/$n" > "$W/$n.txt" 2> "$W/$n.log" || echo "lamina failed" >&2; keep $n
  fi
done
# the symmetric branch from Ca = 0.2 with this binary (c3e-4's steps, no eigenvalues)
if part3 c3e-4_to0.25_s10; then
  $T $B continue --param ca --from 0.2 --to 0.25 --max-points 10 --eigs 0 --branches 1 --set c=3e-4 --ds 0.05 --ds-max 0.3 $S \
    --out "$W/c3e-4_to0.25_s10" > "$W/c3e-4_to0.25_s10.txt" 2> "$W/c3e-4_to0.25_s10.log" || echo "lamina failed" >&2; keep c3e-4_to0.25_s10
fi
# Newton at Ca = 0.245 from that branch's point at Ca = 0.24618 (its frame 5)
if part3 steady_c3e-4_from_cont; then
  ckpt_from_frame "$W/c3e-4_to0.25_s10" 5 "$W/ckpt_c3e-4_to0.25_s10_p5"
  $T $B steady --set ca=0.245 --set c=3e-4 --set init.from="$W/ckpt_c3e-4_to0.25_s10_p5" $S --out "$W/steady_c3e-4_from_cont" \
    > "$W/steady_c3e-4_from_cont.txt" 2> "$W/steady_c3e-4_from_cont.log" || echo "lamina failed" >&2; keep steady_c3e-4_from_cont
fi
# B's branch followed (no eigenvalues) down from Ca = 0.245 (leaves [0.18, 0.245] at 0.120), on
# from there to Ca ~ 0 (--from as typed, 0.1200516, against the checkpoint's 0.1200522: Newton's
# first point is on the same branch), and up to 0.31
if part3 c3e-4_B_down; then
  $T $B continue --param ca --from 0.245 --to 0.18 --max-points 20 --eigs 0 --branches 1 --set c=3e-4 --ds 0.05 --ds-max 0.3 \
    --set init.from="$W/s10_rest_c3e-4_ca0.245" $S --out "$W/c3e-4_B_down" > "$W/c3e-4_B_down.txt" 2> "$W/c3e-4_B_down.log" \
    || echo "lamina failed" >&2; keep c3e-4_B_down
fi
if part3 c3e-4_B_up; then
  $T $B continue --param ca --from 0.245 --to 0.31 --max-points 20 --eigs 0 --branches 1 --set c=3e-4 --ds 0.05 --ds-max 0.3 \
    --set init.from="$W/s10_rest_c3e-4_ca0.245" $S --out "$W/c3e-4_B_up" > "$W/c3e-4_B_up.txt" 2> "$W/c3e-4_B_up.log" \
    || echo "lamina failed" >&2; keep c3e-4_B_up
fi
if part3 c3e-4_B_down2; then
  $T $B continue --param ca --from 0.1200516 --to 0.01 --max-points 20 --eigs 0 --branches 1 --set c=3e-4 --ds 0.05 --ds-max 0.3 \
    --set init.from="$W/c3e-4_B_down" $S --out "$W/c3e-4_B_down2" > "$W/c3e-4_B_down2.txt" 2> "$W/c3e-4_B_down2.log" \
    || echo "lamina failed" >&2; keep c3e-4_B_down2
fi
# --- Task: full spectra (6 rightmost) on the c = 1e-5 unstable tilted branch and the middle branch ---
# the tilted branch again without eigenvalues (c1e-5_tilted's command, 15 points, --eigs 0) from
# the 2026-12-16 c1e-5_pitchfork's last point, then `steady --eigs 6` at three of its points (their
# Ca as branch.csv prints it, 10 decimals: Newton takes 1-2 steps)
if part3 c1e-5_tilted_s10; then
  $T $B continue --param ca --from 0.2278146806966921 --to 0.19 --max-points 15 --eigs 0 --branches 1 --set c=1e-5 --ds 0.05 \
    --ds-max 0.3 --set init.from="$OLD/rectp_c1e-5_pitchfork" $S --out "$W/c1e-5_tilted_s10" \
    > "$W/c1e-5_tilted_s10.txt" 2> "$W/c1e-5_tilted_s10.log" || echo "lamina failed" >&2; keep c1e-5_tilted_s10
fi
for i in 10 13 7 11 12; do
  n=steady_c1e-5_tilted_unst_p$i
  if part3 $n; then
    ckpt_from_frame "$W/c1e-5_tilted_s10" $i "$W/ckpt_c1e-5_tilted_s10_p$i"
    $T $B steady --eigs 6 --set ca="$(ca_of_row "$W/c1e-5_tilted_s10" $i)" --set c=1e-5 --set init.from="$W/ckpt_c1e-5_tilted_s10_p$i" $S \
      --out "$W/$n" > "$W/$n.txt" 2> "$W/$n.log" || echo "lamina failed" >&2; keep $n
  fi
done
# and the tilted branch's first point, next to the pitchfork: the 2026-12-16 c1e-5_pitchfork's last point itself
if part3 steady_c1e-5_tilted_unst_p0; then
  $T $B steady --eigs 6 --set ca=0.2278146806966921 --set c=1e-5 --set init.from="$OLD/rectp_c1e-5_pitchfork" $S \
    --out "$W/steady_c1e-5_tilted_unst_p0" > "$W/steady_c1e-5_tilted_unst_p0.txt" 2> "$W/steady_c1e-5_tilted_unst_p0.log" \
    || echo "lamina failed" >&2; keep steady_c1e-5_tilted_unst_p0
fi
# time stepping (imex) from two of them with init.noise = 1e-4 l_min (all three components): lz
# grows or decays at the rightmost out-of-plane eigenvalue
for i in p10 p13; do
  n=noise_c1e-5_tilted_unst_$i
  if part3 $n; then
    $T $B run $S --set time.method=imex --set ca="$(lastca steady_c1e-5_tilted_unst_$i)" --set c=1e-5 \
      --set init.from="$W/steady_c1e-5_tilted_unst_$i" --set init.noise=1e-4 --set stop.t_max=6 --set stop.steady_tol=1e-12 \
      --set output.every=0.25 --out "$W/$n" > "$W/$n.txt" 2> "$W/$n.log" || echo "lamina failed" >&2; keep $n
  fi
done
# p0's Arnoldi run ended unconverged: again without the preconditioner's coarse-mesh correction
if part3 steady_c1e-5_tilted_unst_p0_nocoarse; then
  LAMINA_COARSE=off $T $B steady --eigs 6 --set ca=0.2278146806966921 --set c=1e-5 --set init.from="$OLD/rectp_c1e-5_pitchfork" $S \
    --out "$W/steady_c1e-5_tilted_unst_p0_nocoarse" > "$W/steady_c1e-5_tilted_unst_p0_nocoarse.txt" \
    2> "$W/steady_c1e-5_tilted_unst_p0_nocoarse.log" || echo "lamina failed" >&2; keep steady_c1e-5_tilted_unst_p0_nocoarse
fi
# p0 again with 10 eigenvalues (all converge: two nearly double out-of-plane pairs), and a noise run from it
if part3 steady_c1e-5_tilted_unst_p0_eigs10; then
  $T $B steady --eigs 10 --set ca=0.2278146806966921 --set c=1e-5 --set init.from="$OLD/rectp_c1e-5_pitchfork" $S \
    --out "$W/steady_c1e-5_tilted_unst_p0_eigs10" > "$W/steady_c1e-5_tilted_unst_p0_eigs10.txt" \
    2> "$W/steady_c1e-5_tilted_unst_p0_eigs10.log" || echo "lamina failed" >&2; keep steady_c1e-5_tilted_unst_p0_eigs10
fi
if part3 noise_c1e-5_tilted_unst_p0; then
  $T $B run $S --set time.method=imex --set ca=0.2278146806966921 --set c=1e-5 --set init.from="$OLD/rectp_c1e-5_pitchfork" \
    --set init.noise=1e-4 --set stop.t_max=1.6 --set stop.steady_tol=1e-12 --set output.every=0.05 --out "$W/noise_c1e-5_tilted_unst_p0" \
    > "$W/noise_c1e-5_tilted_unst_p0.txt" 2> "$W/noise_c1e-5_tilted_unst_p0.log" || echo "lamina failed" >&2; keep noise_c1e-5_tilted_unst_p0
fi
# the out-of-plane crossing between p12 and p13: one continuation step from p12 (ds 0.3, as
# c1e-5_tilted's step there) with 3 eigenvalues of the full spectrum, the crossing located
# (--branches 1: not switched onto)
if part3 c1e-5_tilted_unst_oopbp; then
  $T $B continue --param ca --from 0.1972325009 --to 0.19 --max-points 3 --eigs 3 --branches 1 --set c=1e-5 --ds 0.3 --ds-max 0.3 \
    --set init.from="$W/steady_c1e-5_tilted_unst_p12" $S --out "$W/c1e-5_tilted_unst_oopbp" > "$W/c1e-5_tilted_unst_oopbp.txt" \
    2> "$W/c1e-5_tilted_unst_oopbp.log" || echo "lamina failed" >&2; keep c1e-5_tilted_unst_oopbp
fi
# the middle symmetric branch: point 9 of the 2026-12-16 c1e-5 (Ca = 0.2235645, l = 8.763)
if part3 steady_c1e-5_middle_p9; then
  ckpt_from_frame "$OLD/rectp_c1e-5_eigs" 9 "$W/ckpt_c1e-5_middle_p9"
  $T $B steady --eigs 6 --set ca="$(ca_of_row "$OLD/rectp_c1e-5_eigs" 9)" --set c=1e-5 --set init.from="$W/ckpt_c1e-5_middle_p9" $S \
    --out "$W/steady_c1e-5_middle_p9" > "$W/steady_c1e-5_middle_p9.txt" 2> "$W/steady_c1e-5_middle_p9.log" || echo "lamina failed" >&2; keep steady_c1e-5_middle_p9
fi
if part3 noise_c1e-5_middle_p9; then
  $T $B run $S --set time.method=imex --set ca=0.2235644997 --set c=1e-5 --set init.from="$W/steady_c1e-5_middle_p9" \
    --set init.noise=1e-4 --set stop.t_max=1.6 --set stop.steady_tol=1e-12 --set output.every=0.05 --out "$W/noise_c1e-5_middle_p9" \
    > "$W/noise_c1e-5_middle_p9.txt" 2> "$W/noise_c1e-5_middle_p9.log" || echo "lamina failed" >&2; keep noise_c1e-5_middle_p9
fi
R=validation/rectangle-bifurcation/results
python3 validation/rectangle-bifurcation/postprocess.py
