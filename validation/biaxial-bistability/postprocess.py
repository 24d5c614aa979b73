"""Paper Fig. 13 a, c (biaxial extension, Yeoh disc c = 1e-4, rectangle c = 1e-5): the steady
branches l(Ca) of `lamina continue` in results/*/, their folds (manifest.json) and, for the
*_eigs cases, the in-plane stability per point. For comparison: the neo-Hookean biaxial branches
(../critical-ca-shapes/results/{disc,rectangle}_biaxial) and the square c = 1e-4
(../brinkman-alpha/results/reg_biaxial). Writes results/summary.md, results/summary.csv and
results/branches.png (matplotlib; the plot is skipped if it is missing). python3 + numpy."""
import csv
import glob
import json
import os
import re

import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from post import read_branch  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
R = os.path.join(HERE, "results")
V = os.path.join(HERE, "..")


def branch(d):
    return read_branch(d)


def wall(d):
    for log in glob.glob(os.path.join(d, "*.log")):
        m = re.findall(r"wall_s=([0-9.]+)", open(log).read())
        if m:
            return float(m[-1])
    return float("nan")


def case(d):
    m = json.load(open(os.path.join(d, "manifest.json")))
    b = branch(d)
    folds = [f for f in m["folds"] if f["kind"] == "fold"]
    return m, b, folds


cases = sorted(d for d in glob.glob(os.path.join(R, "*")) if os.path.exists(os.path.join(d, "branch.csv")))
refs = [os.path.join(V, "brinkman-alpha", "results", "reg_biaxial"),
        os.path.join(V, "critical-ca-shapes", "results", "disc_biaxial"),
        os.path.join(V, "critical-ca-shapes", "results", "rectangle_biaxial")]
rows = []
for d in cases + refs:
    if not os.path.exists(os.path.join(d, "manifest.json")):
        continue
    m, b, folds = case(d)
    sc = m["scene"]
    r = dict(case=os.path.relpath(d, R), shape=sc["sheet"]["shape"], res=sc["sheet"]["resolution"], c=sc["c"],
             points=len(b["param"]), eigs=m.get("eigs", 0),
             folds=" ".join("%.6f (l %.3f)" % (f["param"], f["l"]) for f in folds),
             branch_points=" ".join("%s %.6f (l %.3f)" % ("located" if f["kind"] == "branch_point" else "unlocated candidate", f["param"], f["l"]) for f in m.get("branch_points", [])),
             ca_first=b["param"][0], ca_last=b["param"][-1], l_last=b["l"][-1],
             lz_max=float(np.nanmax(np.abs(b["lz"]))), wall_s=wall(d), message=m.get("message", ""))
    if len(folds) >= 2:
        r["window"] = folds[0]["param"] - folds[1]["param"]
    else:
        r["window"] = ""
    if m.get("eigs", 0):
        u = b["unstable"]
        r["unstable_counts"] = " ".join("%d" % x if not np.isnan(x) else "-" for x in u)
    else:
        r["unstable_counts"] = ""
    rows.append(r)

keys = ["case", "shape", "res", "c", "points", "eigs", "folds", "window", "branch_points", "ca_first", "ca_last",
        "l_last", "lz_max", "wall_s", "unstable_counts", "message"]
with open(os.path.join(R, "summary.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: r[k] for k in keys})
with open(os.path.join(R, "summary.md"), "w") as f:
    f.write("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n")
    for r in rows:
        f.write("| " + " | ".join(("%.6g" % r[k]) if isinstance(r[k], float) else str(r[k]) for k in keys) + " |\n")
print(open(os.path.join(R, "summary.md")).read())

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib missing: no plot")
    raise SystemExit(0)

fig, axs = plt.subplots(1, 3, figsize=(15, 4.5))
panels = [("disc", "disc_c1e-4", os.path.join(V, "critical-ca-shapes", "results", "disc_biaxial"), "(a) disc, c = 1e-4"),
          ("square", None, os.path.join(V, "brinkman-alpha", "results", "reg_biaxial"), "(b) square, c = 1e-4 (../brinkman-alpha)"),
          ("rectangle", "rect_c1e-5", os.path.join(V, "critical-ca-shapes", "results", "rectangle_biaxial"), "(c) rectangle, c = 1e-5")]
for ax, (shape, name, ref, title) in zip(axs, panels):
    if shape == "square":
        m, b, folds = case(ref)
        ax.plot(b["param"], b["l"], "k.-", label="lamina, no eigenvalues")
        for fo in folds:
            ax.plot(fo["param"], fo["l"], "rs")
    else:
        m, b, _ = case(ref)
        ax.plot(b["param"], b["l"], "--", color="lightblue", label="neo-Hookean (../critical-ca-shapes)")
        m, b, folds = case(os.path.join(R, name))
        ax.plot(b["param"], b["l"], "k.-", label="lamina, no eigenvalues")
        for fo in folds:
            ax.plot(fo["param"], fo["l"], "rs")
        de = os.path.join(R, name + "_eigs")
        if os.path.exists(os.path.join(de, "manifest.json")):
            m, b, folds = case(de)
            u = b["unstable"]
            st = (u == 0) & (b["fold"] == 0)
            ax.plot(b["param"][st], b["l"][st], "o", mfc="none", color="tab:blue", ms=8, label="in-plane stable")
            ax.plot(b["param"][u > 0], b["l"][u > 0], "x", color="tab:red", ms=8, label="in-plane unstable")
    ax.set_title(title)
    ax.set_xlabel("Ca")
    ax.set_ylabel("l (= l_x)")
    ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(R, "branches.png"), dpi=110)
