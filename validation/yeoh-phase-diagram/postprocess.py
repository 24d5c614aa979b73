"""Phase diagram of the Yeoh disc in planar extension: Ca_c (the compact branch's fold) and Ca_s
(the stretched branch's fold) against c, from the manifests of `lamina continue` here
(results/c*/) and in ../yeoh-s-curve/results (c = 2e-5, 1e-4), with the neo-Hookean Ca_c from
../newton/results/fold_disc20. Writes results/phase.csv, results/phase.md, results/phase.png and
results/branches.png (l against Ca for every c)."""
import csv
import glob
import json
import os
import re
import sys

try:
    import numpy as np
    import matplotlib
except ImportError:
    import subprocess
    subprocess.check_call([sys.executable, "-m", "pip", "install", "numpy", "matplotlib"])
    import numpy as np
    import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
R = os.path.join(HERE, "results")
dirs = sorted(glob.glob(os.path.join(R, "c*"))) + [os.path.join(HERE, "..", "yeoh-s-curve", "results", d) for d in ("c2e-5", "c1e-4")]


def wall(d):
    for p in glob.glob(os.path.join(d, "*.log")):
        m = re.search(r"wall_s=([0-9.]+)", open(p).read())
        if m:
            return float(m.group(1))
    return float("nan")


def branch(d):
    with open(os.path.join(d, "branch.csv")) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


rows = []
for d in dirs:
    mp = os.path.join(d, "manifest.json")
    if not os.path.exists(mp):
        continue
    m = json.load(open(mp))
    c = m["scene"]["c"]
    folds = sorted(m.get("folds", []), key=lambda f: f["l"])
    b = branch(d)
    r = dict(c=c, ca_c="", l_c="", ca_s="", l_s="", width="", points=len(b["param"]),
             ca_last=b["param"][-1], l_last=b["l"][-1], wall_s=wall(d),
             source=os.path.relpath(d, HERE), message=m.get("message", ""))
    if len(folds) >= 1:
        r["ca_c"], r["l_c"] = folds[0]["param"], folds[0]["l"]
    if len(folds) >= 2:
        r["ca_s"], r["l_s"] = folds[1]["param"], folds[1]["l"]
        r["width"] = r["ca_c"] - r["ca_s"]
    if len(folds) > 2:
        r["message"] += "; %d folds" % len(folds)
    rows.append(r)
rows.sort(key=lambda r: r["c"])
nh = json.load(open(os.path.join(HERE, "..", "newton", "results", "fold_disc20", "manifest.json")))["folds"][0]

keys = list(rows[0].keys())
with open(os.path.join(R, "phase.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys)
    w.writeheader()
    w.writerow(dict(c=0.0, ca_c=nh["param"], l_c=nh["l"], source="../newton/results/fold_disc20", message="neo-Hookean"))
    w.writerows(rows)


def fmt(v, p="%.7f"):
    return p % v if v != "" else "—"


with open(os.path.join(R, "phase.md"), "w") as f:
    f.write("| c | Ca_c (l) | Ca_s (l) | Ca_c - Ca_s | points | last point (Ca, l) | wall s | source |\n|---|---|---|---|---|---|---|---|\n")
    f.write("| 0 | %.7f (%.3f) | — | — | | | | ../newton/results/fold_disc20 |\n" % (nh["param"], nh["l"]))
    for r in rows:
        f.write("| %g | %s (%s) | %s (%s) | %s | %d | %.4f, %.3f | %.0f | %s |\n" % (
            r["c"], fmt(r["ca_c"]), fmt(r["l_c"], "%.3f"), fmt(r["ca_s"]), fmt(r["l_s"], "%.3f"),
            fmt(r["width"], "%.5f"), r["points"], r["ca_last"], r["l_last"], r["wall_s"], r["source"]))
print(open(os.path.join(R, "phase.md")).read())

# phase diagram
bi = [r for r in rows if r["ca_s"] != ""]
fig, ax = plt.subplots(figsize=(5.5, 4))
cc = [0.0] + [r["c"] for r in bi]
cac = [nh["param"]] + [r["ca_c"] for r in bi]
cas = [r["ca_s"] for r in bi]
ax.plot(cc, cac, "o-", color="C0", label="Ca_c (compact branch fold)")
ax.plot([r["c"] for r in bi], cas, "s-", color="C3", label="Ca_s (stretched branch fold)")
if bi:
    ax.fill_between([r["c"] for r in bi], cas, [r["ca_c"] for r in bi], color="0.85", label="bistable (lamina)")
mono = [r for r in rows if r["ca_c"] == ""]
for r in mono:
    ax.axvline(r["c"], color="k", ls=":", lw=1)
    ax.text(r["c"], 0.305, " no fold\n c=%g" % r["c"], fontsize=7)
ax.set_xlabel("c (Yeoh)")
ax.set_ylabel("Ca")
ax.set_title("Yeoh disc, planar extension, 20 rings (lamina)", fontsize=9)
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(os.path.join(R, "phase.png"), dpi=130)

fig, ax = plt.subplots(figsize=(6, 4.2))
for r in rows:
    b = branch(os.path.join(HERE, r["source"]))
    ax.plot(b["param"], b["l"], ".-", ms=3, lw=1, label="c = %g" % r["c"])
ax.set_xlabel("Ca")
ax.set_ylabel("steady l (= l_x)")
ax.set_xlim(0.2, 0.45)
ax.legend(fontsize=7)
ax.set_title("steady branches (lamina continue, 20 rings)", fontsize=9)
fig.tight_layout()
fig.savefig(os.path.join(R, "branches.png"), dpi=130)

# where the bistability ends: extrapolate the window Ca_c - Ca_s of the two largest bistable c
# to zero, linearly and with the cusp scaling width ~ (c* - c)^(3/2) (width^(2/3) linear in c)
if len(bi) >= 2:
    (c1, w1), (c2, w2) = [(r["c"], r["width"]) for r in bi[-2:]]
    lin = c2 + w2 * (c2 - c1) / (w1 - w2)
    a1, a2 = w1 ** (2 / 3), w2 ** (2 / 3)
    cusp = c2 + a2 * (c2 - c1) / (a1 - a2)
    msg = ("bistability end, extrapolated from c = %g (width %.5f) and %g (width %.5f): "
           "c* = %.3g (linear), %.3g (cusp scaling width^(2/3) linear)" % (c1, w1, c2, w2, lin, cusp))
    print(msg)
    with open(os.path.join(R, "phase.md"), "a") as f:
        f.write("\n" + msg + "\n")
