#!/usr/bin/env python3
"""Run FMM3D's Stokes FMM (PyPI `fmm3dpy`) on the same points as `lamina bench fmm` and append
its rows to the same CSV, then redraw the time-vs-error plot with both codes (PNG).

Usage (from the repository root):

    pip install fmm3dpy==2.1.0 numpy matplotlib
    lamina bench fmm --sizes 1000,10000,100000 --points-dir /tmp/lamina-pts \
        --out validation/fmm/bench.csv --plot validation/fmm/bench.svg
    python3 benches/fmm3d_compare.py --points-dir /tmp/lamina-pts --csv validation/fmm/bench.csv \
        --png validation/fmm/bench.png

Conventions (FMM3D): G = (I/r + x x^T/r^3) / (8 pi) -- the same Oseen tensor as lamina with
viscosity 1 -- no self term; `stfmm3d(eps, sources, stoklet, ifppreg=1)` with (3, N) arrays;
v2.1.0 returns `pot` with shape (1, 3, N) or (3, N). The errors are measured against lamina's
direct sum on the same check targets as the lamina rows (`err_targets` of the direct row, taken
as evenly spaced indices exactly as lamina does), computed here with `st3ddir` when N is small
and with a numpy direct sum over the check targets otherwise.
"""
import argparse
import csv
import os
import time

import numpy as np


def load(points_dir, n):
    p = np.fromfile(os.path.join(points_dir, f"points_{n}.f64"), dtype="<f8").reshape(n, 3)
    f = np.fromfile(os.path.join(points_dir, f"forces_{n}.f64"), dtype="<f8").reshape(n, 3)
    return p, f


def direct_at(p, f, idx):
    """Oseen sum at p[idx] from all points (self term skipped), numpy, in blocks."""
    out = np.zeros((len(idx), 3))
    inv8pi = 1.0 / (8.0 * np.pi)
    for s in range(0, len(idx), 256):
        t = p[idx[s:s + 256]]
        d = t[:, None, :] - p[None, :, :]
        r2 = np.einsum("ijk,ijk->ij", d, d)
        with np.errstate(divide="ignore"):
            ir = np.where(r2 > 0, 1.0 / np.sqrt(r2), 0.0)
        df = np.einsum("ijk,jk->ij", d, f)
        out[s:s + 256] = inv8pi * (ir @ f + np.einsum("ij,ijk->ik", df * ir ** 3, d))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points-dir", required=True)
    ap.add_argument("--csv", default="validation/fmm/bench.csv")
    ap.add_argument("--png", default="validation/fmm/bench.png")
    ap.add_argument("--tols", default="1e-3,1e-6,1e-9")
    ap.add_argument("--max-n", type=int, default=100000)
    args = ap.parse_args()
    import fmm3dpy

    rows = list(csv.DictReader(open(args.csv)))
    fieldnames = list(rows[0].keys())
    directs = {int(r["n"]): r for r in rows if r["impl"] == "direct"}
    new = []
    for n in sorted(directs):
        if n > args.max_n or not os.path.exists(os.path.join(args.points_dir, f"points_{n}.f64")):
            continue
        p, f = load(args.points_dir, n)
        m = int(directs[n]["err_targets"])
        idx = np.arange(n) if m == n else ((np.arange(m) + 0.5) * (n / m)).astype(np.int64)
        ref = direct_at(p, f, idx)
        for tol in [float(t) for t in args.tols.split(",")]:
            t0 = time.perf_counter()
            out = fmm3dpy.stfmm3d(eps=tol, sources=p.T.copy(), stoklet=f.T.copy(), ifppreg=1)
            t = time.perf_counter() - t0
            pot = np.asarray(out.pot).reshape(3, n).T
            e = pot[idx] - ref
            l2 = np.linalg.norm(e) / np.linalg.norm(ref)
            mx = np.max(np.linalg.norm(e, axis=1)) / np.max(np.linalg.norm(ref, axis=1))
            print(f"fmm3d n {n:8d} eps {tol:.0e}: {t:8.3f} s relL2 {l2:.2e} max {mx:.2e}")
            r = {k: "" for k in fieldnames}
            r.update(impl="fmm3dpy_2.1.0_1thread", kernel="oseen", points="disc", n=n, tol=f"{tol:e}",
                     t_first_s=f"{t:.5f}", t_eval_s=f"{t:.5f}", rel_l2=f"{l2:.3e}", rel_max=f"{mx:.3e}",
                     err_targets=m, direct_estimated=directs[n]["direct_estimated"],
                     machine=directs[n]["machine"] + "; fmm3dpy wheel")
            new.append(r)
    rows = [r for r in rows if not r["impl"].startswith("fmm3dpy")] + new
    with open(args.csv, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fieldnames)
        w.writeheader()
        w.writerows(rows)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not available: no PNG")
        return
    fig, ax = plt.subplots(figsize=(8, 5.5))
    ns = sorted({int(r["n"]) for r in rows if r["impl"] != "direct"})
    cmap = plt.get_cmap("tab10")
    for i, n in enumerate(ns):
        for impl, mk, ls in [("lamina_fmm", "o", "-"), ("fmm3dpy_2.1.0_1thread", "s", ":")]:
            sel = [r for r in rows if r["impl"] == impl and int(r["n"]) == n and float(r["rel_l2"]) > 0]
            if sel:
                sel.sort(key=lambda r: float(r["rel_l2"]))
                ax.loglog([float(r["rel_l2"]) for r in sel], [float(r["t_eval_s"]) for r in sel], mk + ls,
                          color=cmap(i), label=f"{'lamina' if impl == 'lamina_fmm' else 'FMM3D'} N={n}")
        if n in directs:
            ax.axhline(float(directs[n]["t_eval_s"]), color=cmap(i), ls="--", lw=0.8)
    ax.set_xlabel("relative L2 error vs direct sum")
    ax.set_ylabel("time per evaluation [s]")
    ax.set_title("Oseen FMM on unit-disc points (dashed: lamina direct sum)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(args.png, dpi=120)
    print("wrote", args.csv, args.png)


if __name__ == "__main__":
    main()
