"""Paper Fig. 10 b, d, e (rectangle, planar extension, Yeoh c = 1e-5, 3e-4 and more): the branches of
`lamina continue` in results/c*/ (l and mirror_y against Ca, by branch; in-plane stable points
as open circles, unstable as crosses; folds and branch points from manifest.json). c = 7e-5
(Fig. 10c) is ../rectangle-pitchfork/results/branch, drawn for comparison; a case named *_tilted
follows a tilted branch from a tilted state (init.from), so its branch 0 is tilted. Writes
results/summary.txt, results/branches.png (one column per c) and results/phase.png (folds and
branch points against c, cf. Fig. 10e) (matplotlib; skipped if missing)."""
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


def fmt_eig(re_, im, oop):
    z = "%.4f" % re_ if abs(im) < 1e-12 else "%.4f%+.4fi" % (re_, im)
    return "%s (%s)" % (z, "out of plane" if oop > 0.5 else "in plane")


# results/oop/: the out-of-plane stability of flat states (full spectrum, no --eigs-in-plane):
# `lamina steady --eigs N` folders (eigenvalues.csv) and `lamina continue --eigs N` folders
# (branch.csv, eigK_oop the out-of-plane share of eigenvector K); summary in results/oop/summary.txt
oo = []
for d in sorted(glob.glob(os.path.join(R, "oop", "*"))):
    if not os.path.exists(os.path.join(d, "manifest.json")):
        continue
    m = json.load(open(os.path.join(d, "manifest.json")))
    name, sc = os.path.basename(d), m["scene"]
    if os.path.exists(os.path.join(d, "eigenvalues.csv")):
        ev = list(csv.DictReader(open(os.path.join(d, "eigenvalues.csv"))))
        ob = list(csv.DictReader(open(os.path.join(d, "observables.csv"))))[-1]
        oo.append("%s (steady, c = %g): Ca = %r, l = %.4f, lz = %.2e, mirror_y %s, outcome %s, wall %.0f s" % (
            name, sc["c"], sc["ca"], float(ob["l"]), float(ob["lz"]), ob.get("mirror_y", "-"), m.get("outcome"), wall(d)))
        oo.append("  rightmost eigenvalues (full spectrum): " + ", ".join(
            fmt_eig(float(e["re"]), float(e["im"]), float(e["out_of_plane"]))
            + ("" if e.get("converged", "true") == "true" else " [not converged, residual %s]" % e["residual"]) for e in ev))
    elif os.path.exists(os.path.join(d, "newton.csv")):
        # `lamina steady` without eigenvalues: the state Newton reached
        ob = list(csv.DictReader(open(os.path.join(d, "observables.csv"))))[-1]
        oo.append("%s (steady, c = %g, init.noise %s): Ca = %r, outcome %s, %s Newton steps, l = %.6f, dmax = %.6f, area = %.6f, "
                  "e_elastic = %.6f, lz = %.2e, mirror_x %.2e, mirror_y %.2e; wall %.0f s" % (
                      name, sc["c"], sc.get("init", {}).get("noise"), sc["ca"], m.get("outcome"), m.get("newton_steps"),
                      float(ob["l"]), float(ob["dmax"]), float(ob["area"]), float(ob["e_elastic"]), float(ob["lz"]),
                      float(ob["mirror_x"]), float(ob["mirror_y"]), wall(d)))
    elif os.path.exists(os.path.join(d, "observables.csv")) and "steps" in m and max(
            abs(float(x["lz"])) for x in csv.DictReader(open(os.path.join(d, "observables.csv")))) == 0.0:
        # time stepping of a flat state with an in-plane perturbation (z = 0 exactly): l, the
        # mirror observables and the elastic energy at the start and the end
        ob = list(csv.DictReader(open(os.path.join(d, "observables.csv"))))
        f = lambda r, k: float(r[k])
        oo.append("%s (run, flat, c = %g, Ca = %r, %s): t = 0 .. %g, l %.6f -> %.6f, e_elastic %.6f -> %.6f, "
                  "mirror_x %.2e -> %.2e, mirror_y %.2e -> %.2e; wall %.0f s" % (
                      name, sc["c"], sc["ca"], sc.get("time", {}).get("method"), f(ob[-1], "t"), f(ob[0], "l"), f(ob[-1], "l"),
                      f(ob[0], "e_elastic"), f(ob[-1], "e_elastic"), f(ob[0], "mirror_x"), f(ob[-1], "mirror_x"),
                      f(ob[0], "mirror_y"), f(ob[-1], "mirror_y"), wall(d)))
    elif os.path.exists(os.path.join(d, "observables.csv")) and "steps" in m:
        # time stepping from a steady state with a seeded perturbation: the growth rate of lz
        # (least squares on log lz over the outputs of the second half of the run with lz < 5e-3,
        # the linear regime)
        ob = list(csv.DictReader(open(os.path.join(d, "observables.csv"))))
        t = np.array([float(x["t"]) for x in ob])
        lz = np.array([float(x["lz"]) for x in ob])
        my = np.array([float(x["mirror_y"]) for x in ob])
        sel = (t >= t[-1] / 2) & (lz < 5e-3)
        rate = np.polyfit(t[sel], np.log(lz[sel]), 1)[0]
        oo.append("%s (run, c = %g, Ca = %r, init.noise %s): t = 0 .. %g, lz %.2e -> %.2e, fitted growth rate of lz "
                  "(t = %g .. %g, lz < 5e-3) %.4f; l %.5f -> %.5f, mirror_y %.4e -> %.4e; wall %.0f s" % (
                      name, sc["c"], sc["ca"], sc.get("init", {}).get("noise"), t[-1], lz[0], lz[-1], t[sel][0], t[sel][-1],
                      rate, float(ob[0]["l"]), float(ob[-1]["l"]), my[0], my[-1], wall(d)))
    elif os.path.exists(os.path.join(d, "branch.csv")):
        b = read_branch(d)
        oo.append("%s (continue, c = %g): %d points, %s, wall %.0f s" % (name, sc["c"], len(b["param"]), m.get("message"), wall(d)))
        for fo in m.get("folds", []):
            oo.append("  fold on branch %s at Ca = %.7f, l = %.4f" % (fo.get("branch", 0), fo["param"], fo["l"]))
        for bp in m.get("branch_points", []):
            ev = bp.get("eigenvalue")
            oo.append("  %s at Ca = %.7f, l = %.4f, critical eigenvalue %s" % (
                bp.get("kind"), bp["param"], bp["l"], "-" if ev is None else "%.2e" % ev))
        ks = sorted(int(k[3:-3]) for k in b if re.fullmatch(r"eig\d+_re", k))
        for i in range(len(b["param"])):
            e = [fmt_eig(b["eig%d_re" % k][i], b["eig%d_im" % k][i], b["eig%d_oop" % k][i]) for k in ks
                 if not np.isnan(b["eig%d_re" % k][i])]
            oo.append("  Ca = %.6f, l = %.3f, mirror_y %.4f, unstable %s (in-plane %s): %s" % (
                b["param"][i], b["l"][i], b["mirror_y"][i], "-" if np.isnan(b["unstable"][i]) else "%d" % b["unstable"][i],
                "-" if np.isnan(b.get("unstable_in_plane", b["unstable"] * np.nan)[i]) else "%d" % b["unstable_in_plane"][i],
                ", ".join(e) if e else "no eigenvalues"))
if oo:
    open(os.path.join(R, "oop", "summary.txt"), "w").write("\n".join(oo) + "\n")
    print("\n".join(oo))

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib missing: no plot")
    raise SystemExit(0)

def kind(b, s):
    """What a branch (rows s, the located branch point's row left out) is, by its asymmetries:
    symmetric (both mirrors kept), tilted (both broken: the tilt keeps only the half turn about
    z) or mirror_y (y -> -y broken, x -> -x kept)."""
    s = s & (b["branch_point"] != 1)
    mx, my = np.nanmax(b["mirror_x"][s]), np.nanmax(b["mirror_y"][s])
    if max(mx, my) < 1e-6:
        return "symmetric"
    return "tilted" if mx > 1e-6 else "mirror_y"


COL = {"symmetric": "k", "tilted": "tab:orange", "mirror_y": "tab:green"}
noeigs = {c: b for (name, c, m, b) in data if name.endswith("_noeigs")}
cs = sorted({c for (name, c, m, b) in data if not name.endswith("_noeigs")})
# one column per c: every case of that c drawn together (the located points of every run)
fig, axs = plt.subplots(2, len(cs), figsize=(5 * len(cs), 8), squeeze=False)
# the phase diagram (Fig. 10e): folds and branch points against c
ph = {}
for (name, c, m, b) in data:
    kinds = {k: kind(b, b["branch"] == k) for k in np.unique(b["branch"])}
    for fo in m.get("folds", []):
        ph.setdefault(("fold", kinds[fo.get("branch", 0)]), set()).add((c, round(fo["param"], 7)))
    for bp in m.get("branch_points", []):
        if bp.get("kind") != "branch_point":
            continue
        t = bp.get("switched_to")
        ph.setdefault(("bp", kinds[t] if t is not None else "unswitched"), set()).add((c, round(bp["param"], 7)))
    if name.endswith("_noeigs"):
        continue
    j = cs.index(c)
    ax0, ax1 = axs[0, j], axs[1, j]
    if c in noeigs:
        ax0.plot(noeigs[c]["param"], noeigs[c]["l"], "--", color="0.6", lw=0.8, label="symmetric, --eigs 0")
    for k, kd in kinds.items():
        s = b["branch"] == k
        for key, ax in [("l", ax0), ("mirror_y", ax1)]:
            ln = s & (b["branch_point"] != 1)  # the located branch point's row comes last: no line through it
            ax.plot(b["param"][ln], b[key][ln], "-", color=COL[kd], lw=1, label=kd if key == "l" else None)
            crit = (b["fold"] == 1) | (b["branch_point"] == 1)
            st = s & (b["unstable"] == 0) & ~crit
            un = s & (b["unstable"] > 0)
            ax.plot(b["param"][st], b[key][st], "o", mfc="none", color=COL[kd])
            ax.plot(b["param"][un], b[key][un], "x", color=COL[kd])
    for fo in m.get("folds", []):
        ax0.plot(fo["param"], fo["l"], "rs")
    for bp in m.get("branch_points", []):
        ax0.plot(bp["param"], bp["l"], "b^")
for j, c in enumerate(cs):
    axs[0, j].set_title("rectangle, planar, c = %g" % c)
    axs[0, j].set_ylabel("l")
    axs[1, j].set_ylabel("mirror_y")
    axs[1, j].set_xlabel("Ca")
    h, lab = axs[0, j].get_legend_handles_labels()
    keep = [i for i in range(len(lab)) if lab[i] not in lab[:i]]
    axs[0, j].legend([h[i] for i in keep], [lab[i] for i in keep], fontsize=8,
                     title="o stable, x unstable (in-plane); red folds, blue branch points", title_fontsize=7)
fig.tight_layout()
fig.savefig(os.path.join(R, "branches.png"), dpi=80)

fig, ax = plt.subplots(figsize=(6.5, 4.5))
style = {
    ("fold", "symmetric"): ("ks-", "symmetric folds (Ca_c, Ca_{s,s})"),
    ("bp", "tilted"): ("b^-", "tilting branch point"),
    ("fold", "tilted"): ("s-", "tilted fold Ca_{s,a}"),
    ("bp", "mirror_y"): ("gv", "mirror_y branch point"),
    ("fold", "mirror_y"): ("gs", "fold of the mirror_y branch"),
    ("bp", "unswitched"): ("g1", "branch point not switched onto (mode not checked)"),
}
# an unswitched branch point that another run switched onto is that one
known = [x for k in ph if k[0] == "bp" and k[1] != "unswitched" for x in ph[k]]
ph[("bp", "unswitched")] = {(c, v) for (c, v) in ph.get(("bp", "unswitched"), set())
                            if not any(c == c2 and abs(v - v2) < 1e-5 for c2, v2 in known)}
for key, (fmt, lab) in style.items():
    pts = sorted(ph.get(key, set()))
    if key == ("fold", "symmetric"):
        # the upper and the lower fold of each c, as two lines
        for sel, name in [(max, "Ca_c"), (min, "Ca_{s,s}")]:
            q = {}
            for c, v in pts:
                q.setdefault(c, []).append(v)
            xy = [(c, sel(v)) for c, v in sorted(q.items()) if sel is max or max(v) - min(v) > 1e-4]
            ax.plot([x for x, _ in xy], [y for _, y in xy], "ks-" if sel is max else "ko--", mfc="none", label="symmetric fold " + name)
        continue
    if fmt.startswith("s-"):
        ax.plot([x for x, _ in pts], [y for _, y in pts], "s-", color="tab:orange", label=lab)
    else:
        # one value per c (the runs that locate the same point agree to 1e-6)
        q = {}
        for c, v in pts:
            q.setdefault(c, v)
        ax.plot(list(q), list(q.values()), fmt, label=lab)
ax.set_xscale("log")
ax.set_xlabel("c (Yeoh)")
ax.set_ylabel("Ca")
ax.set_title("rectangle, planar: folds and branch points (cf. Fig. 10e)", fontsize=10)
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(R, "phase.png"), dpi=100)
