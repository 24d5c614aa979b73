#!/usr/bin/env bash
# Session 12 (2026-12-25, shared machine): the commands behind this folder's files. Not a single
# pipeline: BASE is a build of cf62b5a (the commit before session 11's FMM changes, extracted with
# `git archive cf62b5a`, with this branch's fmm/examples/cpu_eval.rs copied in); NEW this branch.
set -euo pipefail
BASE=${BASE:?path of the base tree}; NEW=${NEW:-.}
# 1. the 1e6 / 1e-6 bisect: work per evaluation (process CPU, 1 thread), base and new side by side
for t in "$BASE" "$NEW"; do (cd "$t" && cargo build --release -p lamina-fmm --example cpu_eval --example quick); done
RAYON_NUM_THREADS=1 "$BASE/target/release/examples/cpu_eval" 1000000 1e-6 2 > cpu_1e6_1thread_base.txt &
RAYON_NUM_THREADS=1 "$NEW/target/release/examples/cpu_eval" 1000000 1e-6 2 > cpu_1e6_1thread_main.txt
wait
# 2. two threads, whole process (5 evaluations of 1e6 points at p 9, leaf 2048), alternated
for i in 1 2; do for t in "$BASE" "$NEW"; do
  NODIRECT=1 RAYON_NUM_THREADS=2 /usr/bin/time -f "%U user %S sys %e wall %M KB" "$t/target/release/examples/quick" 1000000 9 2048
done; done > quick_1e6_2threads.txt 2>&1
# 3. the P2P loops, one thread, pairs per CPU second; LAMINA_AVX2_NO_FMA=1 gives the unfused form.
# throughput_fma.txt: the build with the fused form but the array loops (tp-fma), nofma=1 / 0;
# throughput_fused.txt: that build (fma-nofma=0) against this branch's per-lane loop (fused-*).
cargo build --release -p lamina-kernels --example throughput   # copied to tp-fused (tp-fma likewise)
for i in 1 2 3 4 5; do for v in fma:0 fused:0 fused:1; do b=${v%:*}; m=${v#*:}
  LAMINA_AVX2_NO_FMA=$m ./tp-$b 2000 | grep -v "par=true" | sed "s/^/$b-nofma=$m /"
done; done > throughput_fused.txt
# 4. the divider's cost and the clock (C, for the measurement only)
gcc -O2 -mavx2 -mfma divider.c -o /tmp/divider && /tmp/divider
cc -O1 ../clock.c -o /tmp/clock && /tmp/clock
# 5. in the loop: one evaluation of the regularized Stokeslet at the 100-ring disc's kappa on 20201
# stretched-disc points, FMM (tol 1e-6) against the symmetric direct sum, process CPU, 1 thread
for m in 0 1; do LAMINA_AVX2_NO_FMA=$m RAYON_NUM_THREADS=1 KAPPA=218.42 SX=1.73 DIRECT=1 \
  "$NEW/target/release/examples/cpu_eval" 20201 1e-6 3; done > inloop_2e4.txt
for lf in 512 1024 2048 4096; do LEAF=$lf RAYON_NUM_THREADS=1 KAPPA=218.42 SX=1.73 \
  "$NEW/target/release/examples/cpu_eval" 20201 1e-6 3 | grep -v checksum; done > inloop_2e4_leaf.txt
# 6. the fused form inside the FMM: lamina bench, 1 thread, the same binary with and without
for i in 1 2; do for m in 1 0; do LAMINA_AVX2_NO_FMA=$m "$NEW/target/release/lamina" bench fmm --threads 1 \
  --sizes 100000 --tols 1e-6 --repeat 3 --fmm-cache off --out /tmp/b.csv 2>&1 | grep -E "passes|fmm "; done; done \
  > bench_1e5_1thread_fma.txt
