"""Rigid-limit cross-check of the paper's model validation (no simulator needed).

For the paper's disc mesh at several resolutions (rings n: 1 + 2 n (n+1) nodes, l_min = 1/n),
solve the no-slip system  sum_j G_k(X_i - X_j) F_j = -v_inf(X_i)  (dense Cholesky) with
k = 2.1842 / l_min, then evaluate the perturbation velocity sum_j G_k(x - X_j) F_j along the line
through [1, 1, 100] and compare it with the analytic rigid-disc solution (analytic.py).

Writes rigid_limit_profiles.csv, rigid_limit_summary.csv, and (with plot.py) the figure.
Usage: python3 rigid_limit.py [RINGS ...]     (default 10 14 20 28 40)
"""
import csv
import os
import sys
import time

try:
    import numpy as np
    import scipy  # noqa: F401
except ImportError:  # for humans running this by hand
    import subprocess
    subprocess.check_call([sys.executable, "-m", "pip", "install", "numpy", "scipy", "matplotlib"])
    import numpy as np
from scipy.linalg import cho_factor, cho_solve

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import analytic  # noqa: E402
import stokeslet  # noqa: E402

KAPPA_LMIN = 2.1842
R_LINE = np.logspace(-2, 2, 81)  # distance from the disc centre along [1,1,100]


def run(rings):
    t0 = time.time()
    x = stokeslet.disc_nodes(rings)
    lmin = stokeslet.min_distance(x)
    k = KAPPA_LMIN / lmin
    M = stokeslet.mobility_matrix(x, k)
    rhs = -analytic.v_inf(x).ravel()
    F = cho_solve(cho_factor(M, lower=True, overwrite_a=True), rhs).reshape(-1, 3)
    del M
    # residual of the no-slip condition (recomputed matrix-free)
    res = np.max(np.abs(stokeslet.velocity(x, x, F, k) + analytic.v_inf(x)))
    pts = analytic.line_points(R_LINE)
    up = stokeslet.velocity(pts, x, F, k)
    ua = analytic.u_pert(pts)
    # stresslet-like first moments (force on the fluid); analytic: sum x F_x = sum y F_y = -16/3
    Sxx = float(np.sum(x[:, 0] * F[:, 0]))
    Syy = float(np.sum(x[:, 1] * F[:, 1]))
    # on-axis point Z = 2
    z2 = np.array([[0.0, 0.0, 2.0]])
    uz2 = stokeslet.velocity(z2, x, F, k)[0, 2]
    uz2_a = analytic.u_pert(z2)[0, 2]
    wall = time.time() - t0
    return dict(rings=rings, N=len(x), lmin=lmin, kappa=k, F=F, up=up, ua=ua, Sxx=Sxx, Syy=Syy,
                uz2=uz2, uz2_a=uz2_a, res=res, sumF=np.abs(F.sum(0)).max(), wall=wall)


def main(rings_list):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "2")
    results = [run(n) for n in rings_list]
    with open(os.path.join(HERE, "rigid_limit_profiles.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rings", "N", "l_min", "kappa", "r", "vp_norm_num", "vp_norm_analytic", "rel_err"])
        for R in results:
            nn = np.linalg.norm(R["up"], axis=1)
            na = np.linalg.norm(R["ua"], axis=1)
            for r, a, b in zip(R_LINE, nn, na):
                w.writerow([R["rings"], R["N"], f"{R['lmin']:.6g}", f"{R['kappa']:.6g}", f"{r:.6g}",
                            f"{a:.8e}", f"{b:.8e}", f"{(a - b) / b:.6e}"])
    with open(os.path.join(HERE, "rigid_limit_summary.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rings", "N", "h=l_min", "kappa", "Sxx=sum_xFx", "Sxx_analytic", "Sxx_rel_err",
                    "uz_p(Z=2)", "uz_p_analytic(Z=2)", "uz_rel_err(Z=2)", "vp_rel_err(r=10)",
                    "max_abs_rel_err(r>=1)", "noslip_residual", "max|sum F|", "wall_s"])
        S_a = -16.0 / 3.0
        for R in results:
            nn = np.linalg.norm(R["up"], axis=1)
            na = np.linalg.norm(R["ua"], axis=1)
            rel = (nn - na) / na
            i10 = np.argmin(np.abs(R_LINE - 10.0))
            far = R_LINE >= 1.0
            w.writerow([R["rings"], R["N"], f"{R['lmin']:.6g}", f"{R['kappa']:.6g}", f"{R['Sxx']:.6f}",
                        f"{S_a:.6f}", f"{(R['Sxx'] - S_a) / S_a:.5f}", f"{R['uz2']:.6e}", f"{R['uz2_a']:.6e}",
                        f"{(R['uz2'] - R['uz2_a']) / R['uz2_a']:.5f}", f"{rel[i10]:.5f}",
                        f"{np.max(np.abs(rel[far])):.5f}", f"{R['res']:.2e}", f"{R['sumF']:.2e}",
                        f"{R['wall']:.1f}"])
            print(f"rings {R['rings']:3d} N {R['N']:5d} h {R['lmin']:.4f}: Sxx {R['Sxx']:.4f} "
                  f"({(R['Sxx'] - S_a) / S_a:+.2%}), uz(Z=2) {(R['uz2'] - R['uz2_a']) / R['uz2_a']:+.2%}, "
                  f"|v_p|(r=10) {rel[i10]:+.2%}, residual {R['res']:.1e}, {R['wall']:.1f} s", flush=True)


def kappa_sweep(rings=20, values=(1.0, 1.5, 2.1842, 3.0, 4.0, 6.0)):
    """Sensitivity of the rigid-limit result to k l_min at one resolution (information only: the
    validation uses the paper's 2.1842)."""
    global KAPPA_LMIN
    keep = KAPPA_LMIN
    with open(os.path.join(HERE, "rigid_limit_kappa_sweep.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rings", "kappa_lmin", "Sxx_rel_err", "uz_rel_err(Z=2)", "vp_rel_err(r=10)"])
        for v in values:
            KAPPA_LMIN = v
            R = run(rings)
            nn = np.linalg.norm(R["up"], axis=1)
            na = np.linalg.norm(R["ua"], axis=1)
            i10 = np.argmin(np.abs(R_LINE - 10.0))
            S_a = -16.0 / 3.0
            row = [rings, v, (R["Sxx"] - S_a) / S_a, (R["uz2"] - R["uz2_a"]) / R["uz2_a"],
                   (nn[i10] - na[i10]) / na[i10]]
            w.writerow([row[0], row[1]] + [f"{a:.5f}" for a in row[2:]])
            print("kappa sweep", row, flush=True)
    KAPPA_LMIN = keep


if __name__ == "__main__":
    if sys.argv[1:2] == ["--kappa-sweep"]:
        kappa_sweep()
    else:
        args = [int(a) for a in sys.argv[1:]] or [10, 14, 20, 28, 40]
        main(args)
