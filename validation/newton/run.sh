#!/usr/bin/env bash
# Newton-Krylov steady states, stability and the Ca_c fold on the paper's disc (20 rings, 841
# nodes), neo-Hookean, planar extension, K_B = 1e-3, direct sum; and GMRES iterations per Newton
# step against mesh size. From the repository root:  bash validation/newton/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet
B=./target/release/lamina
R=validation/newton/results
mkdir -p $R
# the Ca_c fold on the paper's mesh (no eigenvalues: the fold alone)
/usr/bin/time -v $B continue --param ca --from 0.33 --to 0.36 --ds 0.02 --max-points 12 --eigs 0 -q \
  --set sheet.resolution=20 --out $R/fold_disc20 --force --threads 2 > $R/fold_disc20.txt 2> $R/fold_disc20.time
# steady states and rightmost eigenvalues at the Ca of the time-stepped runs
for ca in 0.30 0.32 0.33 0.335; do
  $B steady --out $R/disc20_ca$ca --force --set ca=$ca --set sheet.resolution=20 --eigs 3 -q --threads 2 > $R/disc20_ca$ca.txt
done
# iterations per Newton step against mesh size (Ca = 0.3, from rest)
for rings in 10 20 40; do
  $B steady --out $R/iters_r$rings --force --set ca=0.3 --set sheet.resolution=$rings -q --threads 2 > $R/iters_r$rings.txt
done
