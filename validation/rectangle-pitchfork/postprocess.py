#!/usr/bin/env python3
"""Rectangle, Yeoh c = 7e-5 (paper Fig. 10): the bifurcation diagram from results/branch
(l and mirror_y against Ca, by branch, stable solid, unstable dashed; folds and branch points),
the out-of-plane growth rates of the flat compact state (results/oop_*: a log-linear fit of lz(t)
over the second half), and the transient from rest (results/transient). Writes results/summary.txt
and results/pitchfork.png."""
import csv
import json
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "common"))
import post  # noqa: E402,F401  (installs numpy/matplotlib when missing)

import numpy as np  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RES = os.path.join(HERE, "results")


def rows(path):
    return list(csv.DictReader(open(path)))


def main():
    out = []
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.6))
    b = os.path.join(RES, "branch")
    if os.path.isdir(b):
        br = rows(os.path.join(b, "branch.csv"))
        man = json.load(open(os.path.join(b, "manifest.json")))
        out.append("branch: %d points, %s" % (len(br), man.get("message")))
        for fo in man.get("folds", []):
            out.append("  fold on branch %s at Ca = %.7f, l = %.4f" % (fo.get("branch", 0), fo["param"], fo["l"]))
        for bp in man.get("branch_points", []):
            out.append(
                "  %s on branch %s at Ca = %.7f (bracket %.6f..%.6f), l = %.4f, eigenvalue %s, switched to %s"
                % (bp["kind"], bp.get("branch", 0), bp["param"], bp["bracket"][0], bp["bracket"][1], bp["l"],
                   bp.get("eigenvalue"), bp.get("switched_to"))
            )
        for k in sorted({int(r["branch"]) for r in br}):
            pts = [r for r in br if int(r["branch"]) == k and r["branch_point"] == "0"]
            # split by stability
            seg, segs = [], []
            for r in pts:
                un = r["unstable"] not in ("", "0")
                if seg and seg[-1][2] != un:
                    segs.append(seg)
                    seg = [seg[-1][:2] + (un,) + seg[-1][3:]]
                seg.append((float(r["param"]), float(r["l"]), un, float(r["mirror_y"])))
            if seg:
                segs.append(seg)
            for s in segs:
                un = s[-1][2]
                style = "--" if un else "-"
                col = "C0" if k == 0 else "C%d" % (k + 1)
                ax[0].plot([p[0] for p in s], [p[1] for p in s], style, color=col,
                           label="branch %d %s" % (k, "unstable" if un else "stable"))
                ax[1].plot([p[0] for p in s], [p[3] for p in s], style, color=col)
            if pts:
                out.append("  branch %d: Ca %.4f..%.4f, l %.3f..%.3f, max mirror_y %.3e" % (
                    k, min(float(r["param"]) for r in pts), max(float(r["param"]) for r in pts),
                    min(float(r["l"]) for r in pts), max(float(r["l"]) for r in pts),
                    max(float(r["mirror_y"]) for r in pts)))
        for bp in man.get("branch_points", []):
            if bp["kind"] == "branch_point":
                ax[0].plot([bp["param"]], [bp["l"]], "ks")
        for fo in man.get("folds", []):
            ax[0].plot([fo["param"]], [fo["l"]], "ro")
        ax[0].set_xlabel("Ca")
        ax[0].set_ylabel("l (x-extent)")
        ax[0].set_title("steady branches, c = 7e-5 (in-plane stability)")
        ax[0].legend(fontsize=7)
        ax[1].set_xlabel("Ca")
        ax[1].set_ylabel("mirror_y (asymmetry about the x axis)")
        ax[1].set_yscale("symlog", linthresh=1e-6)
        ax[1].set_title("symmetry breaking")
    for ca in ("0.19", "0.2054"):
        d = os.path.join(RES, "oop_" + ca)
        if not os.path.isdir(d):
            continue
        o = rows(os.path.join(d, "observables.csv"))
        t = np.array([float(r["t"]) for r in o])
        lz = np.array([float(r["lz"]) for r in o])
        h = t >= t[-1] / 2
        rate = np.polyfit(t[h], np.log(lz[h]), 1)[0]
        out.append("out-of-plane check at Ca = %s: lz %.3e -> %.3e, growth rate %.4f per unit time (last half)" % (
            ca, lz[0], lz[-1], rate))
        ax[2].semilogy(t, lz, label="Ca = %s (rate %.3f)" % (ca, rate))
    ax[2].set_xlabel("t")
    ax[2].set_ylabel("lz")
    ax[2].set_title("flat compact state, perturbed (1e-4 l_min)")
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(RES, "pitchfork.png"), dpi=100)
    d = os.path.join(RES, "transient")
    if os.path.isdir(d):
        t, l, my, lz = [], [], [], []
        t0 = 0.0
        for part in ("transient", "transient2"):
            dp = os.path.join(RES, part)
            if not os.path.isdir(dp):
                continue
            o = rows(os.path.join(dp, "observables.csv"))
            man = json.load(open(os.path.join(dp, "manifest.json")))
            for r in o[1 if t else 0:]:
                t.append(t0 + float(r["t"]))
                l.append(float(r["l"]))
                my.append(float(r["mirror_y"]))
                lz.append(float(r["lz"]))
            out.append("%s (Ca = 0.24, %s): outcome %s at t = %.2f, l = %.4f, mirror_y = %.3e, lz = %.3e" % (
                part, "from rest" if part == "transient" else "continued from its last state",
                man.get("outcome"), t[-1], l[-1], my[-1], lz[-1]))
            t0 = t[-1]
        for q in range(0, len(t), max(1, len(t) // 15)):
            out.append("  t = %7.2f  l = %.4f  mirror_y = %.3e  lz = %.3e" % (t[q], l[q], my[q], lz[q]))
        f2, a2 = plt.subplots(1, 2, figsize=(11, 4))
        a2[0].plot(t, l)
        a2[0].set_xlabel("t")
        a2[0].set_ylabel("l")
        a2[1].semilogy(t, [max(v, 1e-16) for v in my], label="mirror_y")
        a2[1].semilogy(t, [max(v, 1e-16) for v in lz], label="lz")
        a2[1].set_xlabel("t")
        a2[1].legend()
        f2.suptitle("rectangle, c = 7e-5, Ca = 0.24, from rest (paper Fig. 10a)")
        f2.tight_layout()
        f2.savefig(os.path.join(RES, "transient.png"), dpi=100)
    txt = "\n".join(out)
    open(os.path.join(RES, "summary.txt"), "w").write(txt + "\n")
    print(txt)


if __name__ == "__main__":
    main()
