"""Paper Fig. 10 b, d, e (rectangle, planar extension, Yeoh c = 1e-5, 3e-4 and more): the branches of
`lamina continue` in results/c*/ (l and mirror_y against Ca, by branch; in-plane stable points
as open circles, unstable as crosses; folds and branch points from manifest.json). c = 7e-5
(Fig. 10c) is ../rectangle-pitchfork/results/branch, drawn for comparison; a case named *_tilted
follows a tilted branch from a tilted state (init.from), so its branch 0 is tilted. Writes
results/summary.txt and results/branches.png (matplotlib; skipped if missing)."""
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


def load(d):
    return json.load(open(os.path.join(d, "manifest.json"))), read_branch(d)


def wall(d):
    for log in glob.glob(os.path.join(d, "*.log")):
        m = re.findall(r"wall_s=([0-9.]+)", open(log).read())
        if m:
            return float(m[-1])
    return float("nan")


dirs = sorted(glob.glob(os.path.join(R, "c*")))
dirs.append(os.path.join(HERE, "..", "rectangle-pitchfork", "results", "branch"))
out = []
data = []
for d in dirs:
    if not os.path.exists(os.path.join(d, "manifest.json")):
        continue
    m, b = load(d)
    name = os.path.relpath(d, R)
    c = m["scene"]["c"]
    if name.endswith("_tilted"):
        out.append("(%s: branch 0 is a tilted branch, started from a tilted state by init.from)" % name)
    out.append("%s (c = %g): %d points, %s, wall %.0f s" % (name, c, len(b["param"]), m.get("message"), wall(d)))
    for fo in m.get("folds", []):
        out.append("  fold on branch %s at Ca = %.7f, l = %.4f" % (fo.get("branch", 0), fo["param"], fo["l"]))
    for bp in m.get("branch_points", []):
        ev = bp.get("eigenvalue")
        out.append("  %s on branch %s at Ca = %.7f, l = %.4f, critical eigenvalue %s, bracket %s, switched to %s" % (
            bp.get("kind"), bp.get("branch", 0), bp["param"], bp["l"], "-" if ev is None else "%.2e" % ev,
            bp.get("bracket"), bp.get("switched_to", bp.get("child"))))
    for k in np.unique(b["branch"]):
        s = b["branch"] == k
        u = b["unstable"][s]
        out.append("  branch %d: %d points, Ca %.4f..%.4f, l %.3f..%.3f, max mirror_y %.3e, unstable in-plane counts %s" % (
            k, s.sum(), np.nanmin(b["param"][s]), np.nanmax(b["param"][s]), np.nanmin(b["l"][s]), np.nanmax(b["l"][s]),
            np.nanmax(b["mirror_y"][s]), " ".join("-" if np.isnan(x) else "%d" % x for x in u)))
        if k > 0:
            # the first point of a switched branch: which mirror symmetry the critical mode breaks
            i = np.flatnonzero(s)[0]
            out.append("    its first point: Ca = %.6f, l = %.4f, mirror_x %.3e, mirror_y %.3e, mirror_z %.3e" % (
                b["param"][i], b["l"][i], b["mirror_x"][i], b["mirror_y"][i], b["mirror_z"][i]))
    data.append((name, c, m, b))
open(os.path.join(R, "summary.txt"), "w").write("\n".join(out) + "\n")
print("\n".join(out))

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib missing: no plot")
    raise SystemExit(0)

noeigs = {c: b for (name, c, m, b) in data if name.endswith("_noeigs")}
data = [x for x in data if not x[0].endswith("_noeigs")]
fig, axs = plt.subplots(2, len(data), figsize=(5 * len(data), 8), squeeze=False)
for j, (name, c, m, b) in enumerate(data):
    if c in noeigs and not name.endswith("_pitchfork"):
        axs[0, j].plot(noeigs[c]["param"], noeigs[c]["l"], "--", color="0.6", label="symmetric, --eigs 0 (wider range)")
    for k in np.unique(b["branch"]):
        s = b["branch"] == k
        # *_tilted: a tilted branch followed on its own (from a tilted point), so its branch 0 is tilted
        tilted = k > 0 or name.endswith("_tilted")
        col = "tab:orange" if tilted else "k"
        lab = ("tilted (branch %d)" % k) if tilted else "symmetric (branch 0)"
        for i, (key, ax) in enumerate([("l", axs[0, j]), ("mirror_y", axs[1, j])]):
            ln = s & (b["branch_point"] != 1)  # the located branch point's row comes last: no line through it
            ax.plot(b["param"][ln], b[key][ln], "-", color=col, label=lab if i == 0 else None)
            crit = (b["fold"] == 1) | (b["branch_point"] == 1)
            st = s & (b["unstable"] == 0) & ~crit
            un = s & (b["unstable"] > 0)
            ax.plot(b["param"][st], b[key][st], "o", mfc="none", color=col)
            ax.plot(b["param"][un], b[key][un], "x", color=col)
    for fo in m.get("folds", []):
        axs[0, j].plot(fo["param"], fo["l"], "rs")
    for bp in m.get("branch_points", []):
        axs[0, j].plot(bp["param"], bp["l"], "b^")
    axs[0, j].set_title("rectangle, planar, c = %g (%s)" % (c, name))
    axs[0, j].set_ylabel("l")
    axs[1, j].set_ylabel("mirror_y")
    axs[1, j].set_xlabel("Ca")
    axs[0, j].legend(fontsize=8, title="o stable, x unstable (in-plane); red folds, blue branch points", title_fontsize=7)
fig.tight_layout()
fig.savefig(os.path.join(R, "branches.png"), dpi=100)
