#!/usr/bin/env python3
"""Run FMM3D's Stokes FMM on the same points as `lamina bench fmm` and append its rows to the same
CSV, then redraw the time-vs-error plot with both codes (PNG). Two FMM3D builds can be run:

* the PyPI `fmm3dpy` 2.1.0 wheel (`--wheel`, the default when no `--fmm3d-lib` is given), 1 thread;
* FMM3D built from the PyPI fmm3dpy 2.1.0 *sdist* by `benches/fmm3d_build.sh` (gfortran -O3
  -march=native -fopenmp, optionally FAST_KER), loaded with ctypes from `--fmm3d-lib`, run on
  `--threads` OpenMP threads (default 2). See validation/fmm/fmm3d_source.md.

Usage (from the repository root):

    pip install fmm3dpy==2.1.0 numpy matplotlib          # wheel rows (optional)
    benches/fmm3d_build.sh --download                    # from-source library in /tmp/fmm3d-src
    lamina bench fmm --sizes 1000,10000,100000 --points-dir /tmp/lamina-pts --out runs/bench-fmm.csv
    python3 benches/fmm3d_compare.py --points-dir /tmp/lamina-pts --csv runs/bench-fmm.csv \
        --fmm3d-lib /tmp/fmm3d-src/libfmm3d_fastker.so --wheel

`--points-dir` (the folder `lamina bench fmm --points-dir` wrote) and `--csv` (its `--out`) are
required: nothing is read or written from a default place. The combined CSV goes to `--out`
(default: back into `--csv`, which the caller named), the plot to `--png` (default: `--out` with
`.png`); the published files in validation/fmm/ are rewritten only by naming them. Arguments and
inputs are checked before FMM3D or numpy is loaded, and nothing is written when no size of the
CSV has its points in `--points-dir`.

Conventions (FMM3D): G = (I/r + x x^T/r^3) / (8 pi) -- the same Oseen tensor as lamina with
viscosity 1 -- no self term; stokeslets only, velocity at the sources (`ifppreg=1`), (3, N)
arrays; the wheel's v2.1.0 `stfmm3d` returns `pot` with shape (1, 3, N) or (3, N). The library
call is checked against the numpy direct sum on 300 random points before any timing. The errors
are measured against a numpy direct sum on the same check targets as the lamina rows
(`err_targets` of the direct row, taken as evenly spaced indices exactly as lamina does).
Timing: `t_first_s` is the first call, `t_eval_s` the best of the `--repeat` - 1 further calls
(FMM3D caches nothing between calls, so the two differ only by warm-up and noise).
When the CSV has `run,build` columns, the lamina rows of `--run` (default: the run of the last
`direct` row) are used and the FMM3D rows get the same `run`; `build` names the FMM3D build.
"""
import argparse
import csv
import ctypes
import hashlib
import os
import sys
import time

np = None  # numpy, imported by main() once the arguments are checked


def load(points_dir, n):
    p = np.fromfile(os.path.join(points_dir, f"points_{n}.f64"), dtype="<f8").reshape(n, 3)
    f = np.fromfile(os.path.join(points_dir, f"forces_{n}.f64"), dtype="<f8").reshape(n, 3)
    return p, f


def direct_at(p, f, idx, pairs=1 << 18):
    """Oseen sum at p[idx] from all points (self term skipped), numpy, in blocks of at most
    `pairs` target-source pairs (a few MB of temporaries, cache-sized, also at N = 1e6)."""
    out = np.zeros((len(idx), 3))
    inv8pi = 1.0 / (8.0 * np.pi)
    n = len(p)
    px, py, pz = (np.ascontiguousarray(p[:, k]) for k in range(3))
    fx, fy, fz = (np.ascontiguousarray(f[:, k]) for k in range(3))
    bt = max(1, min(256, pairs // n))
    bs = min(n, max(1, pairs // bt))
    for s in range(0, len(idx), bt):
        t = p[idx[s:s + bt]]
        for a in range(0, n, bs):
            sl = slice(a, a + bs)
            dx = t[:, 0:1] - px[None, sl]
            dy = t[:, 1:2] - py[None, sl]
            dz = t[:, 2:3] - pz[None, sl]
            r2 = dx * dx + dy * dy + dz * dz
            with np.errstate(divide="ignore"):
                ir = 1.0 / np.sqrt(r2)
            ir[r2 == 0] = 0.0
            df = (dx * fx[sl] + dy * fy[sl] + dz * fz[sl]) * (ir * ir * ir)
            out[s:s + bt, 0] += ir @ fx[sl] + np.einsum("ij,ij->i", df, dx)
            out[s:s + bt, 1] += ir @ fy[sl] + np.einsum("ij,ij->i", df, dy)
            out[s:s + bt, 2] += ir @ fz[sl] + np.einsum("ij,ij->i", df, dz)
    return inv8pi * out


def reference(points_dir, p, f, idx):
    """direct_at, cached in points_dir under a hash of the points, forces and targets."""
    h = hashlib.sha1(p.tobytes() + f.tobytes() + idx.tobytes()).hexdigest()[:12]
    path = os.path.join(points_dir, f"direct_{len(p)}_{len(idx)}_{h}.f64")
    if os.path.exists(path):
        return np.fromfile(path, dtype="<f8").reshape(len(idx), 3)
    t0 = time.perf_counter()
    ref = direct_at(p, f, idx)
    print(f"numpy direct sum, n {len(p)} on {len(idx)} targets: {time.perf_counter() - t0:.1f} s (cached in {path})")
    try:
        ref.astype("<f8").tofile(path)
    except OSError:
        pass
    return ref


class Fmm3dLib:
    """stfmm3d_ from a libfmm3d.so built from source (Fortran ABI: everything by reference,
    integer*8). Stokeslets only, velocity at the sources, no targets."""

    def __init__(self, path, threads):
        if not os.path.exists(path):
            raise SystemExit(f"{path} not found: build it with benches/fmm3d_build.sh (see validation/fmm/fmm3d_source.md)")
        self.lib = ctypes.CDLL(os.path.abspath(path))
        self.lib.omp_set_num_threads(ctypes.c_int(threads))
        self.threads = self.lib.omp_get_max_threads()
        if self.threads != threads:
            raise SystemExit(f"{path}: OpenMP gives {self.threads} threads, asked for {threads}")
        self.lib.stfmm3d_.restype = None

    def __call__(self, eps, p, f):
        n = p.shape[0]
        i8 = lambda v: ctypes.byref(ctypes.c_int64(v))
        ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)
        src = np.ascontiguousarray(p)      # (N,3) C order == Fortran source(3,N)
        sto = np.ascontiguousarray(f)      # stoklet(nd=1,3,N)
        pot = np.zeros((n, 3))
        pre = np.zeros(n)
        grad = np.zeros((n, 9))
        dummy = np.zeros(9)
        ier = ctypes.c_int64(0)
        self.lib.stfmm3d_(i8(1), ctypes.byref(ctypes.c_double(eps)), i8(n), ptr(src),
                          i8(1), ptr(sto), i8(0), ptr(dummy), ptr(dummy),     # stresslet off
                          i8(0), ptr(dummy), ptr(dummy),                      # rotlet off
                          i8(0), ptr(dummy), ptr(dummy),                      # doublet off
                          i8(1), ptr(pot), ptr(pre), ptr(grad),
                          i8(0), ptr(dummy), i8(0), ptr(dummy), ptr(dummy), ptr(dummy),
                          ctypes.byref(ier))
        if ier.value != 0:
            raise RuntimeError(f"stfmm3d ier = {ier.value}")
        return pot


def wheel_call():
    import fmm3dpy

    def call(eps, p, f):
        n = p.shape[0]
        out = fmm3dpy.stfmm3d(eps=eps, sources=p.T.copy(), stoklet=f.T.copy(), ifppreg=1)
        return np.asarray(out.pot).reshape(3, n).T
    return call


def self_check(call, name):
    """The convention (kernel, 1/(8 pi), no self term, array layout) on 300 random points."""
    rng = np.random.default_rng(7)
    p = rng.random((300, 3))
    f = rng.standard_normal((300, 3))
    ref = direct_at(p, f, np.arange(300))
    e = np.linalg.norm(call(1e-12, p, f) - ref) / np.linalg.norm(ref)
    print(f"{name}: check on 300 random points at eps 1e-12: relL2 {e:.1e}")
    if not e < 1e-9:
        raise SystemExit(f"{name}: does not match the Oseen direct sum (relL2 {e:.1e})")


def fail(msg):
    print(f"fmm3d_compare.py: error: {msg}", file=sys.stderr)
    raise SystemExit(2)


def main():
    global np
    ap = argparse.ArgumentParser(description="FMM3D rows beside the lamina rows of a `lamina bench fmm` CSV")
    ap.add_argument("--points-dir", required=True,
                    help="the folder `lamina bench fmm --points-dir` wrote (points_N.f64, forces_N.f64)")
    ap.add_argument("--csv", required=True, help="the CSV `lamina bench fmm --out` wrote (read)")
    ap.add_argument("--out", help="the combined CSV (default: back into --csv)")
    ap.add_argument("--png", help="the plot (default: --out with .png)")
    ap.add_argument("--tols", default="1e-3,1e-6,1e-9")
    ap.add_argument("--max-n", type=int, default=100000)
    ap.add_argument("--fmm3d-lib", help="libfmm3d.so built from source (benches/fmm3d_build.sh)")
    ap.add_argument("--threads", type=int, default=2, help="OpenMP threads for --fmm3d-lib")
    ap.add_argument("--fmm3d-impl", help="impl name of the --fmm3d-lib rows "
                    "(default fmm3d_src_2.1.0[_fastker]_<threads>threads from the library's name)")
    ap.add_argument("--fmm3d-build", default="fmm3dpy-2.1.0 sdist; gfortran -O3 -march=native -funroll-loops -fopenmp",
                    help="how --fmm3d-lib was built (written to `build` and `machine`)")
    ap.add_argument("--wheel", action="store_true", help="also run the fmm3dpy wheel (default when no --fmm3d-lib)")
    ap.add_argument("--repeat", type=int, default=2, help="calls per case: the first, then the best of the rest")
    ap.add_argument("--run", help="with a `run` column: the run whose lamina rows to use (default: last direct row's)")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args()
    out = args.out or args.csv
    png = args.png or os.path.splitext(out)[0] + ".png"

    # the inputs, before anything is loaded or written
    if not os.path.isdir(args.points_dir):
        fail(f"--points-dir {args.points_dir}: no such folder (write it with `lamina bench fmm --points-dir DIR`)")
    try:
        with open(args.csv, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as e:
        fail(f"--csv {args.csv}: {e.strerror}")
    if not rows or not {"impl", "n", "err_targets"} <= set(rows[0].keys()):
        fail(f"--csv {args.csv}: not a `lamina bench fmm` CSV (no rows, or no impl/n/err_targets columns)")
    fieldnames = list(rows[0].keys())
    has_run = "run" in fieldnames
    run = None
    if has_run:
        runs = [r["run"] for r in rows if r["impl"] == "direct"]
        run = args.run or (runs[-1] if runs else None)
        print(f"lamina rows of run {run!r}")
    directs = {int(r["n"]): r for r in rows if r["impl"] == "direct" and (run is None or r["run"] == run)}
    if not directs:
        fail(f"--csv {args.csv}: no `direct` rows{f' of run {run!r}' if has_run else ''}")
    sizes = []
    for n in sorted(directs):
        if n > args.max_n:
            continue
        if all(os.path.exists(os.path.join(args.points_dir, f"{w}_{n}.f64")) for w in ("points", "forces")):
            sizes.append(n)
        else:
            print(f"N = {n}: no points_{n}.f64 / forces_{n}.f64 in {args.points_dir}: skipped")
    if not sizes:
        fail(f"--points-dir {args.points_dir} holds the points of none of the CSV's sizes "
             f"{sorted(directs)} (up to --max-n {args.max_n}): nothing to compare, nothing written")

    try:
        import numpy
    except ImportError:
        fail("numpy is needed (pip install numpy)")
    np = numpy

    impls = []  # (impl name, call, build, machine note)
    if args.fmm3d_lib:
        lib = Fmm3dLib(args.fmm3d_lib, args.threads)
        fk = "fastker" in os.path.basename(args.fmm3d_lib)
        name = args.fmm3d_impl or (f"fmm3d_src_2.1.0{'_fastker' if fk else ''}_{args.threads}thread"
                                   f"{'s' if args.threads > 1 else ''}")
        build = f"{args.fmm3d_build}{'; FAST_KER=ON' if fk else ''}"
        self_check(lib, name)
        impls.append((name, lib, build, f"{build}; {lib.threads} OpenMP threads"))
    if args.wheel or not args.fmm3d_lib:
        call = wheel_call()
        self_check(call, "fmm3dpy_2.1.0_1thread")
        impls.append(("fmm3dpy_2.1.0_1thread", call, "fmm3dpy 2.1.0 wheel", "fmm3dpy wheel"))

    new = []
    for n in sizes:
        p, f = load(args.points_dir, n)
        m = int(directs[n]["err_targets"])
        idx = np.arange(n) if m == n else ((np.arange(m) + 0.5) * (n / m)).astype(np.int64)
        ref = reference(args.points_dir, p, f, idx)
        for name, call, build, note in impls:
            for tol_s in args.tols.split(","):
                tol = float(tol_s)
                ts = []
                for _ in range(max(1, args.repeat)):
                    t0 = time.perf_counter()
                    pot = call(tol, p, f)
                    ts.append(time.perf_counter() - t0)
                t_first, t_eval = ts[0], min(ts[1:]) if len(ts) > 1 else ts[0]
                e = pot[idx] - ref
                l2 = np.linalg.norm(e) / np.linalg.norm(ref)
                mx = np.max(np.linalg.norm(e, axis=1)) / np.max(np.linalg.norm(ref, axis=1))
                print(f"{name} n {n:8d} eps {tol:.0e}: first {t_first:8.3f} s, repeat {t_eval:8.3f} s, "
                      f"relL2 {l2:.2e} max {mx:.2e} ({m} targets)")
                r = {k: "" for k in fieldnames}
                r.update(impl=name, kernel="oseen", points="disc", n=n, tol=tol_s.strip(),
                         t_first_s=f"{t_first:.5f}", t_eval_s=f"{t_eval:.5f}", rel_l2=f"{l2:.3e}",
                         rel_max=f"{mx:.3e}", err_targets=m, direct_estimated=directs[n]["direct_estimated"],
                         machine=directs[n]["machine"] + "; " + note)
                if has_run:
                    r.update(run=run, build=build)
                new.append(r)
    key = lambda r: (r.get("run"), r["impl"], int(r["n"]), float(r["tol"]) if r["tol"] else None)
    done = {key(r) for r in new}
    rows = [r for r in rows if key(r) not in done] + new
    tmp = out + ".partial"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fieldnames)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, out)
    print("wrote", out)
    if args.no_plot:
        return
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not available: no PNG")
        return
    if has_run:
        rows = [r for r in rows if r["run"] == run]
    fig, ax = plt.subplots(figsize=(8, 5.5))
    ns = sorted({int(r["n"]) for r in rows if r["impl"] != "direct"})
    peers = sorted({r["impl"] for r in rows if r["impl"].startswith("fmm3d")})
    styles = [("s", ":"), ("^", "-."), ("v", "--"), ("D", ":")]
    cmap = plt.get_cmap("tab10")
    for i, n in enumerate(ns):
        for j, impl in enumerate(["lamina_fmm"] + peers):
            mk, ls = ("o", "-") if j == 0 else styles[(j - 1) % len(styles)]
            sel = [r for r in rows if r["impl"] == impl and int(r["n"]) == n and float(r["rel_l2"]) > 0]
            if sel:
                sel.sort(key=lambda r: float(r["rel_l2"]))
                label = "lamina" if j == 0 else impl
                ax.loglog([float(r["rel_l2"]) for r in sel], [float(r["t_eval_s"]) for r in sel], mk + ls,
                          color=cmap(i), label=f"{label} N={n}")
        if n in directs:
            ax.axhline(float(directs[n]["t_eval_s"]), color=cmap(i), ls="--", lw=0.8)
    ax.set_xlabel("relative L2 error vs direct sum")
    ax.set_ylabel("time per evaluation [s]")
    ax.set_title("Oseen FMM on unit-disc points (dashed: lamina direct sum)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    print("wrote", png)


if __name__ == "__main__":
    main()
