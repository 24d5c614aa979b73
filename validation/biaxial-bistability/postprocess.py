"""Paper Fig. 13 a, c (biaxial extension, Yeoh disc c = 1e-4, rectangle c = 1e-5): the steady
branches l(Ca) of `lamina continue` in results/*/, their folds (manifest.json) and, for the
*_eigs cases, the in-plane stability per point. For comparison: the neo-Hookean biaxial branches
(../critical-ca-shapes/results/{disc,rectangle}_biaxial) and the square c = 1e-4
(../brinkman-alpha/results/reg_biaxial). Also the phase diagram (Fig. 13 d, f): Ca_c and Ca_s against c from
the fold-only cases disc_c* and rect_c* (table in results/summary.md and results/phase.csv, plot
results/phase.png). Writes results/summary.md, results/summary.csv, results/phase.csv,
results/branches.png and results/phase.png (matplotlib; the plot is skipped if it is missing). python3 + numpy."""
import glob
import json
import os
import re

import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from post import read_branch, write_rows_csv  # noqa: E402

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
write_rows_csv(os.path.join(R, "summary.csv"), keys, rows)
with open(os.path.join(R, "summary.md"), "w") as f:
    f.write("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n")
    for r in rows:
        f.write("| " + " | ".join(("%.6g" % r[k]) if isinstance(r[k], float) else str(r[k]) for k in keys) + " |\n")

# Phase diagram (Fig. 13 d, f): the folds of the fold-only cases (no eigenvalues), per shape and c.
# Ca_c is the upper fold (the compact branch ends), Ca_s the lower one (the stretched branch ends).
# Without a fold: the points' Ca range and the smallest secant dCa/dl between neighbouring points
# (how close the branch came to a fold pair at the step size used).
phase = []
for d in cases:
    name = os.path.basename(d)
    if name.endswith("_eigs") or not re.match(r"(disc|rect)_c", name):
        continue
    m, b, folds = case(d)
    sc = m["scene"]
    p = dict(shape=sc["sheet"]["shape"], c=float(sc["c"]), case=name, points=len(b["param"]),
             ca_c="", l_c="", ca_s="", l_s="", window="", window_rel="",
             ca_min=float(np.min(b["param"])), ca_max=float(np.max(b["param"])),
             l_min=float(np.min(b["l"])), l_max=float(np.max(b["l"])), min_secant="", wall_s=wall(d),
             message=m.get("message", ""))
    if len(folds) >= 1:
        p["ca_c"], p["l_c"] = folds[0]["param"], folds[0]["l"]
    if len(folds) >= 2:
        p["ca_s"], p["l_s"] = folds[1]["param"], folds[1]["l"]
        p["window"] = p["ca_c"] - p["ca_s"]
        p["window_rel"] = p["window"] / p["ca_c"]
    if not folds:
        dca, dl = np.diff(b["param"]), np.diff(b["l"])
        ok = dl > 0
        k = int(np.argmin(np.where(ok, dca / np.where(ok, dl, 1), np.inf)))
        p["min_secant"] = "%.2e (l %.2f-%.2f, Ca %.5f-%.5f)" % (dca[k] / dl[k], b["l"][k], b["l"][k + 1], b["param"][k], b["param"][k + 1])
        p["_k"] = k
        p["_b"] = b
    phase.append(p)
phase.sort(key=lambda p: (p["shape"], p["c"]))
cstars = {}
pkeys = ["shape", "c", "case", "ca_c", "l_c", "ca_s", "l_s", "window", "window_rel", "points", "ca_min", "ca_max",
         "l_min", "l_max", "min_secant", "wall_s", "message"]
write_rows_csv(os.path.join(R, "phase.csv"), pkeys, phase)
with open(os.path.join(R, "summary.md"), "a") as f:
    f.write("\n## Phase diagram (Fig. 13 d, f): folds of the fold-only cases (also `phase.csv`)\n\n")
    f.write("| " + " | ".join(pkeys) + " |\n|" + "---|" * len(pkeys) + "\n")
    for p in phase:
        f.write("| " + " | ".join(("%.7g" % p[k]) if isinstance(p[k], float) else str(p[k]) for k in pkeys) + " |\n")
    # where the two folds merge (a cusp): window ~ (c* - c)^(3/2) through the two largest c with folds,
    # and the bracket (largest c with folds, smallest larger c without)
    f.write("\nEnd of bistability per shape: bracket from the runs; c* from window ~ (c* - c)^(3/2) through the "
            "two largest c with a fold pair.\n\n| shape | last c with folds | first c without | c* (cusp fit) |\n|---|---|---|---|\n")
    for shape in ["disc", "rectangle"]:
        two = [p for p in phase if p["shape"] == shape and p["window"] != "" and not p["case"].endswith("_fine")]
        if len(two) < 2:
            continue
        a, b2 = two[-2], two[-1]
        none = [p["c"] for p in phase if p["shape"] == shape and p["ca_c"] == "" and p["c"] > b2["c"]]
        q = (a["window"] / b2["window"]) ** (2.0 / 3.0)
        cstar = (q * b2["c"] - a["c"]) / (q - 1)
        cstars[shape] = cstar
        f.write("| %s | %.4g (window %.3g) | %s | %.4g |\n" % (shape, b2["c"], b2["window"],
                                                              ("%.4g" % min(none)) if none else "-", cstar))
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

# the phase diagram: Ca_c and Ca_s against c, disc and rectangle (their c ranges differ by 20)
fig, axs = plt.subplots(1, 2, figsize=(12, 4.5))
for ax, shape, title in zip(axs, ["disc", "rectangle"], ["(d) disc (841 nodes)", "(f) rectangle 2 x 1 (561 nodes)"]):
    ps = [p for p in phase if p["shape"] == shape and not p["case"].endswith("_fine")]
    two = [p for p in ps if p["ca_s"] != ""]
    one = [p for p in ps if p["ca_c"] != "" and p["ca_s"] == ""]
    none = [p for p in ps if p["ca_c"] == ""]
    if two:
        cc = np.array([p["c"] for p in two])
        ax.fill_between(cc, [p["ca_s"] for p in two], [p["ca_c"] for p in two], color="tab:orange", alpha=0.2,
                        label="bistable (between the folds)")
        ax.plot(cc, [p["ca_c"] for p in two], "o-", color="tab:blue", label="Ca_c (upper fold)")
        ax.plot(cc, [p["ca_s"] for p in two], "s-", color="tab:red", label="Ca_s (lower fold)")
    for p in one:
        ax.plot(p["c"], p["ca_c"], "o", color="tab:blue", mfc="none", ms=9)
        ax.annotate("upper fold only", (p["c"], p["ca_c"]), fontsize=7, xytext=(4, -10), textcoords="offset points")
    for i, p in enumerate(none):
        k, b = p["_k"], p["_b"]
        ax.plot(p["c"], 0.5 * (b["param"][k] + b["param"][k + 1]), "kx", ms=9,
                label="no fold (Ca at the flattest secant)" if i == 0 else None)
    if shape in cstars:
        ax.axvline(cstars[shape], color="grey", ls=":", label="c* = %.3g (cusp fit)" % cstars[shape])
    ax.set_title(title)
    ax.set_xlabel("Yeoh c")
    ax.set_ylabel("Ca")
    ax.legend(fontsize=8, loc="lower right")
fig.tight_layout()
fig.savefig(os.path.join(R, "phase.png"), dpi=110)
