"""The FMM against the direct sum: time against error, one point per tolerance.

    python python/examples/fmm_vs_direct.py [--rings 100] [--out fmm_vs_direct.png]

Points: the nodes of a disc mesh; random forces; the regularized kernel with the paper's
kappa = 2.1842 / l_min. The error is the relative L2 error against the exact direct sum. Each
FMM time is the repeated application of a bound Operator (tree and operators built once), the
case of a solver; the first call, operators included, is printed beside it.
"""

import argparse
import time

import numpy as np

import lamina


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rings", type=int, default=100)
    ap.add_argument("--out", default="fmm_vs_direct.png")
    a = ap.parse_args()
    m = lamina.mesh("disc", a.rings)
    x = m.nodes
    f = np.random.default_rng(0).standard_normal(x.shape)
    kappa = 2.1842 / m.l_min
    t0 = time.perf_counter()
    exact = lamina.evaluate(x, f, kappa=kappa, backend="direct")
    t_direct = time.perf_counter() - t0
    print(f"{len(x)} points; direct sum {t_direct:.3f} s")
    tols = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9]
    times, errors = [], []
    for tol in tols:
        op = lamina.Operator(x, kappa=kappa, backend="fmm", tol=tol)
        t0 = time.perf_counter()
        u = op.apply(f)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        u = op.apply(f)
        t = time.perf_counter() - t0
        err = np.linalg.norm(u - exact) / np.linalg.norm(exact)
        s = op.stats
        print(f"tol {tol:.0e}: order {s['order']:2d}, leaf {s['leaf_size']:3d}, error {err:.2e}, "
              f"apply {t:.3f} s (first call {first:.3f} s)")
        times.append(t)
        errors.append(err)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.loglog(errors, times, "o-", label="FMM (Operator.apply)")
    for tol, e, t in zip(tols, errors, times):
        ax.annotate(f"{tol:.0e}", (e, t), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.axhline(t_direct, color="k", ls="--", label="direct sum")
    ax.set_xlabel("relative L2 error")
    ax.set_ylabel("time per evaluation (s)")
    ax.set_title(f"{len(x)} disc points, regularized kernel")
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"plot: {a.out}")


if __name__ == "__main__":
    main()
