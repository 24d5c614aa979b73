#!/bin/bash
# Session 10 (2026-12-17), the quiet-machine runs behind bench_session10.csv and oneshot_session10.csv,
# as run. OLD = a release build of b60c243 (session start), NEW = a release build of b8ef53e
# (rsqrt14 + FMA Oseen pairs). /tmp/lamina-pts holds `lamina bench fmm --points-dir` output for
# N = 1e5 and 1e6 (seed 1); /tmp/p100000.npy, /tmp/f100000.npy are its 1e5 files saved as .npy
# (numpy.save of the raw f64 arrays reshaped to N x 3). FMM3D: benches/fmm3d_build.sh --download.
set -x
cd /work/main
export OMP_NUM_THREADS=2 PYTHONUNBUFFERED=1
uptime
python3 benches/fmm3d_compare.py --points-dir /tmp/lamina-pts --csv /tmp/q/peer_1e5.csv --no-plot --tols 1e-6,1e-9 --max-n 100000 --fmm3d-lib /tmp/fmm3d-src/libfmm3d_fastker.so --threads 2 --repeat 3
python3 benches/fmm3d_compare.py --points-dir /tmp/lamina-pts --csv /tmp/q/peer_1e5.csv --no-plot --tols 1e-6 --max-n 100000 --fmm3d-lib /tmp/fmm3d-src/libfmm3d_plain.so --threads 2 --repeat 2
uptime
python3 benches/fmm3d_compare.py --points-dir /tmp/lamina-pts --csv /tmp/q/peer_1e6.csv --no-plot --tols 1e-6 --max-n 1000000 --fmm3d-lib /tmp/fmm3d-src/libfmm3d_fastker.so --threads 2 --repeat 2
uptime
python3 benches/fmm3d_compare.py --points-dir /tmp/lamina-pts --csv /tmp/q/peer_1e6.csv --no-plot --tols 1e-9 --max-n 1000000 --fmm3d-lib /tmp/fmm3d-src/libfmm3d_fastker.so --threads 2 --repeat 2
uptime
echo PEER_DONE
