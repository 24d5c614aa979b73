#!/bin/bash
# Session 10 (2026-12-17), the quiet-machine runs behind bench_session10.csv and oneshot_session10.csv,
# as run. OLD = a release build of b60c243 (session start), NEW = a release build of b8ef53e
# (rsqrt14 + FMA Oseen pairs). /tmp/lamina-pts holds `lamina bench fmm --points-dir` output for
# N = 1e5 and 1e6 (seed 1); /tmp/p100000.npy, /tmp/f100000.npy are its 1e5 files saved as .npy
# (numpy.save of the raw f64 arrays reshaped to N x 3). FMM3D: benches/fmm3d_build.sh --download.
# quiet-machine benchmark, 2026-12-17 session 10. Nothing else running.
set -x
cd /tmp/q
OLD=/work/bin/lamina-s10a   # b60c243, session start
NEW=/work/bin/lamina-s10r   # rsqrt14 + FMA Oseen pairs
C=/tmp/q/fmmcache
export PYTHONUNBUFFERED=1
uptime
# warm the operator caches (same operators for both builds)
$NEW bench fmm --sizes 1000 --tols 1e-6,1e-9 --repeat 1 --out /tmp/q/warm.csv --fmm-cache $C >/dev/null 2>&1
for round in 1 2; do
  $OLD bench fmm --sizes 100000 --tols 1e-6,1e-9 --repeat 3 --points-dir /tmp/lamina-pts --out /tmp/q/r${round}_old_1e5.csv --fmm-cache $C 2>&1 | grep "^n "
  $NEW bench fmm --sizes 100000 --tols 1e-6,1e-9 --repeat 3 --points-dir /tmp/lamina-pts --out /tmp/q/r${round}_new_1e5.csv --fmm-cache $C 2>&1 | grep "^n "
  LAMINA_EXACT_RSQRT=1 $NEW bench fmm --sizes 100000 --tols 1e-6,1e-9 --repeat 3 --out /tmp/q/r${round}_newexact_1e5.csv --fmm-cache $C 2>&1 | grep "^n "
done
uptime
# 1e6 at 1e-6, both builds, peak memory
for b in old new; do
  if [ $b = old ]; then X=$OLD; else X=$NEW; fi
  /usr/bin/time -v $X bench fmm --sizes 1000000 --tols 1e-6 --repeat 3 --points-dir /tmp/lamina-pts --out /tmp/q/${b}_1e6.csv --fmm-cache $C > /tmp/q/${b}_1e6.log 2>&1
  grep -E "^n |Maximum resident|Elapsed" /tmp/q/${b}_1e6.log
done
# 1e6 at 1e-9, new build only
/usr/bin/time -v $NEW bench fmm --sizes 1000000 --tols 1e-9 --repeat 2 --points-dir /tmp/lamina-pts --out /tmp/q/new_1e6_1e9.csv --fmm-cache $C > /tmp/q/new_1e6_1e9.log 2>&1
grep -E "^n |Maximum resident|Elapsed" /tmp/q/new_1e6_1e9.log
uptime
# one-shot lamina eval of 1e5 points, warm cache (3x each) and cold (no cache), both builds
for b in old new; do
  if [ $b = old ]; then X=$OLD; else X=$NEW; fi
  for tol in 1e-6 1e-9; do
    for i in 1 2 3; do
      /usr/bin/time -f "$b warm $tol wall %e s peak %M KB" $X eval --kernel oseen --points /tmp/p100000.npy --forces /tmp/f100000.npy --out /tmp/q/u.npy --backend fmm --tol $tol --fmm-cache $C 2>&1 | tail -1
    done
    /usr/bin/time -f "$b cold(off) $tol wall %e s peak %M KB" $X eval --kernel oseen --points /tmp/p100000.npy --forces /tmp/f100000.npy --out /tmp/q/u.npy --backend fmm --tol $tol --fmm-cache off 2>&1 | tail -1
  done
done
uptime
echo LAMINA_DONE
