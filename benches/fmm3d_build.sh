#!/usr/bin/env bash
# Build FMM3D's Stokes FMM (stfmm3d and what it calls: src/Common, src/Laplace, src/Stokes) as a
# shared library from the PyPI *source distribution* fmm3dpy-2.1.0.tar.gz, for the optional peer
# benchmark in benches/fmm3d_compare.py (--fmm3d-lib). Nothing here is part of lamina's own build.
#
# Usage:
#     benches/fmm3d_build.sh [--sdist PATH] [--out DIR] [--fast-ker on|off|both] [--jobs N] [--download]
#
#   --sdist PATH   the sdist tarball (default: $FMM3D_SDIST, else /tmp/fmm3dsd/fmm3dpy-2.1.0.tar.gz)
#   --out DIR      where the build trees and libraries go (default: /tmp/fmm3d-src)
#   --fast-ker X   FMM3D's FAST_KER option (vectorized C++ Laplace kernels, needs g++): on, off or
#                  both (default: both; gives libfmm3d_fastker.so and/or libfmm3d_plain.so)
#   --jobs N       make -j N (default 1: the benchmark machine is small and shared)
#   --download     fetch the tarball from files.pythonhosted.org (curl) when it is missing
#
# It installs nothing. It needs gfortran (and g++ for FAST_KER), make and tar; Debian/Ubuntu:
# `apt-get install -y gfortran g++ make` (run that yourself). When a tool or the tarball is missing
# it says so and exits 0 without building, so callers can treat the peer benchmark as optional.
#
# Flags: FMM3D's own makefile defaults for Linux/gcc, unchanged (printed below), i.e.
#   FFLAGS = -fPIC -O3 -march=native -funroll-loops -std=legacy -w -fopenmp
# -march=native is for this optional peer benchmark only (the library is not portable).
# Threads: OpenMP; set OMP_NUM_THREADS at run time (the compare script sets it from --threads).
set -euo pipefail

SDIST_URL="https://files.pythonhosted.org/packages/0f/96/55f0f344b6bf0f229683b6115e6d43e0d29443db887877bb7888a6834659/fmm3dpy-2.1.0.tar.gz"
SDIST_SHA256="b2de0767fd59c8e7d82c7c624699903f6a902a895ef48407fa444068c939e790"
SDIST="${FMM3D_SDIST:-/tmp/fmm3dsd/fmm3dpy-2.1.0.tar.gz}"
OUT=/tmp/fmm3d-src
FAST=both
JOBS=1
DOWNLOAD=0
while [ $# -gt 0 ]; do
    case "$1" in
        --sdist) SDIST="$2"; shift 2 ;;
        --out) OUT="$2"; shift 2 ;;
        --fast-ker) FAST="$2"; shift 2 ;;
        --jobs) JOBS="$2"; shift 2 ;;
        --download) DOWNLOAD=1; shift ;;
        -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
        *) echo "unknown option $1" >&2; exit 2 ;;
    esac
done
case "$FAST" in on) VARIANTS="fastker" ;; off) VARIANTS="plain" ;; both) VARIANTS="plain fastker" ;;
    *) echo "--fast-ker must be on, off or both" >&2; exit 2 ;; esac

skip() { echo "SKIP (FMM3D not built): $*"; exit 0; }
for tool in gfortran make tar sha256sum; do
    command -v "$tool" >/dev/null || skip "$tool not found (e.g. apt-get install -y gfortran make; not done by this script)"
done
if [[ " $VARIANTS " == *" fastker "* ]] && ! command -v g++ >/dev/null; then
    if [ "$FAST" = on ]; then skip "g++ not found (needed for FAST_KER=ON)"; fi
    echo "note: g++ not found, building without FAST_KER only"; VARIANTS="plain"
fi

if [ ! -f "$SDIST" ]; then
    if [ "$DOWNLOAD" = 1 ]; then
        command -v curl >/dev/null || skip "curl not found for --download"
        mkdir -p "$(dirname "$SDIST")"
        echo "downloading $SDIST_URL -> $SDIST"
        curl -sSfL -o "$SDIST.part" "$SDIST_URL" && mv "$SDIST.part" "$SDIST"
    else
        skip "sdist $SDIST missing; get it with --download, or: curl -LO $SDIST_URL (sha256 $SDIST_SHA256); pip download --no-binary fails to keep it (meson-python metadata step)"
    fi
fi
echo "$SDIST_SHA256  $SDIST" | sha256sum -c --quiet - || { echo "sha256 mismatch for $SDIST" >&2; exit 1; }

# Only the objects stfmm3d needs (the makefile's COMOBJS, LOBJS, STOBJS; no Helmholtz/Maxwell).
COM="besseljs3d cdjseval3d dfft fmmcommon legeexps prini rotgen rotproj rotviarecur tree_routs3d pts_tree3d yrecursion cumsum"
LAP="lwtsexp_sep1 l3dterms l3dtrans laprouts3d lfmm3d lfmm3dwrap lfmm3dwrap_legacy lfmm3dwrap_vec lwtsexp_sep2 lpwrouts lfmm3d_ndiv"
mkdir -p "$OUT"
for v in $VARIANTS; do
    src="$OUT/build-$v"
    rm -rf "$src"; mkdir -p "$src"
    tar xzf "$SDIST" -C "$src" --strip-components=1
    objs=""
    for f in $COM; do objs="$objs src/Common/$f.o"; done
    for f in $LAP; do objs="$objs src/Laplace/$f.o"; done
    if [ "$v" = fastker ]; then
        objs="$objs src/Laplace/lapkernels_fast.o src/Laplace/lndiv_fast.o vec-kernels/src/libkernels.o"
        mk="FAST_KER=ON"
    else
        objs="$objs src/Laplace/lapkernels.o src/Laplace/lndiv.o"
        mk="OMP=ON"
    fi
    objs="$objs src/Stokes/stfmm3d.o src/Stokes/stokkernels.o"
    echo "== building $v ($mk) in $src"
    (cd "$src" && make -n lib $mk OBJS="$objs" | grep -m1 -E '^gfortran .*-c' || true)
    (cd "$src" && make -j"$JOBS" lib $mk OBJS="$objs" >"$OUT/build-$v.log" 2>&1) \
        || { tail -30 "$OUT/build-$v.log"; echo "build $v failed (log $OUT/build-$v.log)" >&2; exit 1; }
    cp "$src/lib/libfmm3d.so" "$OUT/libfmm3d_$v.so"
    # every symbol must resolve (we left Helmholtz/Maxwell out)
    python3 - "$OUT/libfmm3d_$v.so" <<'EOF'
import ctypes, sys
lib = ctypes.CDLL(sys.argv[1])
lib.stfmm3d_
print("ok:", sys.argv[1], "loads; stfmm3d_ found; omp_get_max_threads =", lib.omp_get_max_threads())
EOF
done
echo "built:"; ls -l "$OUT"/libfmm3d_*.so
