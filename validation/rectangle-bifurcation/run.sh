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
python3 validation/rectangle-bifurcation/postprocess.py
