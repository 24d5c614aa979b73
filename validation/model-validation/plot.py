"""Plot the model validation: |v_p| along [1,1,100] (rigid-limit solves and, where present, the
lamina elastic Ca = 0.01 runs) against the analytic rigid disc; relative error vs r; convergence.

Reads rigid_limit_profiles.csv, rigid_limit_summary.csv and elastic_profiles.csv /
elastic_summary.csv (written by postprocess.py from the lamina runs) when present.
Writes model_validation.png.
"""
import csv
import os
import sys

try:
    import numpy as np
    import matplotlib
except ImportError:
    import subprocess
    subprocess.check_call([sys.executable, "-m", "pip", "install", "numpy", "scipy", "matplotlib"])
    import numpy as np
    import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


def read(name):
    p = os.path.join(HERE, name)
    if not os.path.exists(p):
        return []
    with open(p) as f:
        return list(csv.DictReader(f))


def main():
    prof = read("rigid_limit_profiles.csv")
    summ = read("rigid_limit_summary.csv")
    eprof = read("elastic_profiles.csv")
    esumm = read("elastic_summary.csv")
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.8))
    rings = sorted({int(r["rings"]) for r in prof})
    cmap = plt.get_cmap("viridis")
    for i, n in enumerate(rings):
        rows = [r for r in prof if int(r["rings"]) == n]
        r = np.array([float(x["r"]) for x in rows])
        vn = np.array([float(x["vp_norm_num"]) for x in rows])
        va = np.array([float(x["vp_norm_analytic"]) for x in rows])
        c = cmap(i / max(1, len(rings) - 1) * 0.9)
        lab = f"rigid solve, {n} rings (N={rows[0]['N']}, h={float(rows[0]['l_min']):.3g})"
        ax[0].loglog(r, vn, "-", color=c, lw=1, label=lab)
        ax[1].semilogx(r, 100 * (vn - va) / va, "-", color=c, lw=1, label=lab)
        if i == 0:
            ax[0].loglog(r, va, "k-", lw=2.5, alpha=0.35, label="analytic rigid disc")
            ax[0].loglog(r[r > 2], 0.424413 / r[r > 2] ** 2 * 1.0, "k--", lw=1, label=r"$\propto r^{-2}$")
    runs = sorted({x["run"] for x in eprof})
    for j, run in enumerate(runs):
        rows = [x for x in eprof if x["run"] == run]
        r = np.array([float(x["r"]) for x in rows])
        vn = np.array([float(x["vp_norm_num"]) for x in rows])
        va = np.array([float(x["vp_norm_analytic"]) for x in rows])
        ax[0].loglog(r, vn, "o", ms=3.5, mfc="none", color=f"C{j + 1}", label=f"lamina elastic Ca=0.01: {run}")
        ax[1].semilogx(r, 100 * (vn - va) / va, "o", ms=3.5, mfc="none", color=f"C{j + 1}",
                       label=f"lamina elastic Ca=0.01: {run}")
    ax[0].set_xlabel("distance r from the disc centre along [1,1,100]")
    ax[0].set_ylabel(r"$|\mathbf{v}_p|$")
    ax[0].set_title("perturbation velocity, biaxial extension")
    ax[0].legend(fontsize=7)
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set_xlabel("r")
    ax[1].set_ylabel(r"relative error of $|\mathbf{v}_p|$ [%]")
    ax[1].set_ylim(-6, 6)
    ax[1].set_title(r"error vs analytic ($\kappa\, l_{min}$ = 2.1842)")
    ax[1].legend(fontsize=7)
    if summ:
        h = np.array([float(x["h=l_min"]) for x in summ])
        eS = np.array([abs(float(x["Sxx_rel_err"])) for x in summ])
        ez = np.array([abs(float(x["uz_rel_err(Z=2)"])) for x in summ])
        e10 = np.array([abs(float(x["vp_rel_err(r=10)"])) for x in summ])
        ax[2].loglog(h, 100 * eS, "o-", label=r"rigid: $\sum x F_x$ vs $-16/3$")
        ax[2].loglog(h, 100 * ez, "s-", label=r"rigid: $u_{z,p}$ at Z=2")
        ax[2].loglog(h, 100 * e10, "^-", label=r"rigid: $|v_p|$ at r=10")
        p = np.polyfit(np.log(h), np.log(eS), 1)
        ax[2].loglog(h, 100 * np.exp(np.polyval(p, np.log(h))), "k:", lw=1,
                     label=f"fit: error ~ h^{p[0]:.2f}")
        href = np.array([h.min(), h.max()])
        ax[2].loglog(href, 100 * eS.max() * (href / h.max()), "k--", lw=0.5, label="O(h)")
    if esumm:
        h = np.array([float(x["h=l_min"]) for x in esumm])
        e10 = np.array([abs(float(x["vp_rel_err(r=10)"])) for x in esumm])
        eS = np.array([abs(float(x["Sxx_rel_err"])) for x in esumm])
        ax[2].loglog(h, 100 * e10, "^", ms=9, mfc="none", color="C3", label=r"lamina Ca=0.01: $|v_p|$ at r=10")
        eSm = np.array([abs(float(x["Sxx_rel_err_vs_m^3"])) for x in esumm])
        ax[2].loglog(h, 100 * eS, "o", ms=9, mfc="none", color="C4", label=r"lamina Ca=0.01: $\sum x F_x$ vs $-16/3$")
        ax[2].loglog(h, 100 * eSm, "D", ms=9, mfc="none", color="C5",
                     label=r"lamina Ca=0.01: $\sum x F_x$ vs $-16/3\,m^3$ (m: deformed rim radius)")
    ax[2].set_xlabel("h = l_min (disc radius 1)")
    ax[2].set_ylabel("|relative error| [%]")
    ax[2].set_title("convergence with mesh refinement")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    out = os.path.join(HERE, "model_validation.png")
    fig.savefig(out, dpi=120)
    print("wrote", out)


if __name__ == "__main__":
    main()
