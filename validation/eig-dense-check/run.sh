#!/usr/bin/env bash
# The stability eigensolver (lamina::solve::eigs::rightmost_eigenvalues: every eigenvalue right of
# -0.05, shift-invert Krylov-Schur) against a dense eigendecomposition of the full Jacobian J_c
# (assembled column by column from Jacobian products, faer's dense eigensolver), issue 25 item 1.
# The small states are the tests of tests/eigs_dense.rs (part of the suite); the paper meshes
# (validation/newton's 20-ring disc, 841 nodes, J_c 2523 x 2523; validation/rectangle-bifurcation's
# 16-cell rectangle, 561 nodes) are its ignored test paper_mesh_states (minutes), the other
# states of validation/newton (20 rings Ca 0.32, 0.33; Ca 0.3 on 10 rings and from the tilted
# start) its ignored test paper_mesh_states_newton.
# From the repository root:  bash validation/eig-dense-check/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
R=validation/eig-dense-check/results
mkdir -p "$R"
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-2}
grep -m1 'model name' /proc/cpuinfo > "$R/cpu.txt"
cargo test --release --test eigs_dense -- --nocapture --test-threads 1 2>&1 | tee "$R/small.txt"
/usr/bin/time -f wall_s=%e,maxrss_kb=%M cargo test --release --test eigs_dense paper_mesh_states -- --exact --ignored --nocapture --test-threads 1 2>&1 | tee "$R/paper.txt"
/usr/bin/time -f wall_s=%e,maxrss_kb=%M cargo test --release --test eigs_dense paper_mesh_states_newton -- --exact --ignored --nocapture --test-threads 1 2>&1 | tee "$R/paper_newton.txt"
{
  echo "| state | nodes | dim J_c | eigenvalues right of -0.05 (dense) | unstable (verdict) | unstable (dense, Re > 0) | rightmost | max rel. difference to dense | max true residual | shift-invert solves | Krylov-Schur s | dense s |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
  grep -ho '| .*|$' "$R/small.txt" "$R/paper.txt" "$R/paper_newton.txt"
} > "$R/table.md"
cat "$R/table.md"
