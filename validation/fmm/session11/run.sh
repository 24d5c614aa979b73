#!/bin/bash
# Session 11 (2026-12-25): the runs behind validation/fmm/README.md "Session 11", as run, on the
# shared 2-core AMD EPYC VM (four other engineers building and testing: load 13-25).
#   BASE = main's release binary at d064aeb, copied before any change;
#   NEW  = a release build of this branch's tree (`cargo build --release --bin lamina`) that still
#          carried the AVX2 reciprocal-square-root experiment (not shipped); LAMINA_EXACT_RSQRT=1
#          switches it off, which is the shipped code. LAMINA_FMM_DENSE_TRANSLATIONS=1 switches
#          the translations back to the dense kernel matrices in the same binary.
# Tags: new_dense = NEW, exact, dense translations; new = NEW, exact, axis blocks (the branch);
# new_rsqrt = NEW with the AVX2 reciprocal square root on (its leaf pass is not the branch's).
BASE=${BASE:-/work/bin-fmm/lamina-base}
NEW=${NEW:-/work/bin-fmm/lamina-a}
O=validation/fmm/session11
b() { tag=$1; bin=$2; shift 2; /usr/bin/time -v nice -n 5 $bin bench fmm --threads 2 --out $O/$tag.csv "$@" > $O/$tag.log 2>&1; }
one() { b "$@" --sizes 100000 --tols 1e-6,1e-9 --repeat 3; }
grep -m1 'model name' /proc/cpuinfo; uptime
# round 1 (load about 15), one process each, one after the other
one base_1e5_r1 $BASE
LAMINA_EXACT_RSQRT=1 LAMINA_FMM_DENSE_TRANSLATIONS=1 one new_dense_1e5_r1 $NEW
one new_rsqrt_1e5_r1 $NEW
# 1e6 points at 1e-9 (memory), one repeated evaluation
b base_1e6_9 $BASE --sizes 1000000 --tols 1e-9 --repeat 1
LAMINA_EXACT_RSQRT=1 b new_1e6_9 $NEW --sizes 1000000 --tols 1e-9 --repeat 1
# round 2 (load 20-23), beside the 1e6 runs
one base_1e5_r2 $BASE
LAMINA_EXACT_RSQRT=1 LAMINA_FMM_DENSE_TRANSLATIONS=1 one new_dense_1e5_r2 $NEW
LAMINA_EXACT_RSQRT=1 one new_1e5_r2 $NEW
# the P2P loops and the AVX2 reciprocal square root: kernels/examples/throughput.rs of NEW's tree
for i in 1 2; do for e in 1 0; do LAMINA_EXACT_RSQRT=$e ONLY=oseen target/release/examples/throughput 2000; done; done
# 1e6 at 1e-6 (memory)
b base_1e6_6 $BASE --sizes 1000000 --tols 1e-6 --repeat 1
LAMINA_EXACT_RSQRT=1 b new_1e6_6 $NEW --sizes 1000000 --tols 1e-6 --repeat 1
# the M2L transforms, pruned against full: fmm/examples/fft_cost.rs (this branch's build)
target/release/examples/fft_cost 6 9 13 | tee $O/fft_cost.csv
uptime
