#!/usr/bin/env bash
# Newton-Krylov steady states on the paper's disc (20 rings, 841 nodes), neo-Hookean, planar
# extension, K_B = 1e-3, direct sum; and GMRES iterations per Newton step against mesh size.
# Usage: bash validation/newton/run.sh   (from the repository root; writes validation/newton/results/)
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet
B=./target/release/lamina
R=validation/newton/results
mkdir -p $R
# steady states and the rightmost eigenvalues at the Ca of the time-stepped runs
for ca in 0.30 0.32 0.33 0.335; do
  $B steady --out $R/disc20_ca$ca --force --set ca=$ca --eigs 4 -q --threads 2 > $R/disc20_ca$ca.txt
done
# iterations per Newton step against mesh size (Ca = 0.3)
for rings in 10 20 40; do
  $B steady --out $R/iters_r$rings --force --set ca=0.3 --set sheet.resolution=$rings -q --threads 2 > $R/iters_r$rings.txt
done
