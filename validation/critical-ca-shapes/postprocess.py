"""Table and l-Ca plot of the neo-Hookean critical Ca of disc, square and rectangle (planar and
biaxial extension) from the branch.csv / manifest.json of `lamina continue` (results/*/), the disc
in planar extension from ../newton/results/fold_disc20 (its fold) and results/disc_planar_low (its
lower branch, Ca from 0.1). Writes results/summary.csv, results/summary.md, results/l_ca.png."""
import csv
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
NEWTON = os.path.join(HERE, "..", "newton", "results")

# (shape, flow, paper Ca_c, folder with the fold, folder(s) drawn)
CASES = [
    ("disc", "planar", 0.34, os.path.join(NEWTON, "fold_disc20"), ["disc_planar_low", os.path.join(NEWTON, "fold_disc20")]),
    ("square", "planar", 0.214, os.path.join(R, "square_planar"), ["square_planar"]),
    ("rectangle", "planar", 0.228, os.path.join(R, "rectangle_planar"), ["rectangle_planar"]),
    ("disc", "biaxial", 0.391, os.path.join(R, "disc_biaxial"), ["disc_biaxial"]),
    ("square", "biaxial", 0.309, os.path.join(R, "square_biaxial"), ["square_biaxial"]),
    ("rectangle", "biaxial", 0.395, os.path.join(R, "rectangle_biaxial"), ["rectangle_biaxial"]),
]


def branch(d):
    d = d if os.path.isabs(d) else os.path.join(R, d)
    p = os.path.join(d, "branch.csv")
    if not os.path.exists(p):
        return None
    with open(p) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def wall(d):
    """wall_s from the /usr/bin/time line of the progress log (or the newton .time file)."""
    name = os.path.basename(d)
    for p in (os.path.join(d, name + ".log"), d + ".time"):
        if os.path.exists(p):
            s = open(p).read()
            m = re.search(r"wall_s=([0-9.]+)", s)
            if m:
                return float(m.group(1))
            m = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([0-9:.]+)", s)
            if m:
                parts = [float(x) for x in m.group(1).split(":")]
                sec = 0.0
                for x in parts:
                    sec = sec * 60 + x
                return sec
    return float("nan")


rows = []
for shape, flow, paper, fold_dir, _ in CASES:
    b = branch(fold_dir)
    man = os.path.join(fold_dir, "manifest.json")
    if b is None or not os.path.exists(man):
        rows.append(dict(shape=shape, flow=flow, paper=paper, lamina="", diff_pct="", lx="", dmax="", ly="",
                         nodes="", wall_s="", source=os.path.relpath(fold_dir, HERE), note="not run"))
        continue
    m = json.load(open(man))
    folds = m.get("folds", [])
    if not folds:
        rows.append(dict(shape=shape, flow=flow, paper=paper, lamina="", diff_pct="", lx="", dmax="", ly="",
                         nodes=m.get("n_nodes", ""), wall_s=wall(fold_dir), source=os.path.relpath(fold_dir, HERE),
                         note="no fold in [%s, %s]: %s" % (m.get("from"), b["param"].max(), m.get("message"))))
        continue
    ca = folds[0]["param"]
    k = int(np.nanargmin(np.abs(b["param"] - ca) + (1 - b["fold"]) * 10))
    rows.append(dict(shape=shape, flow=flow, paper=paper, lamina="%.7f" % ca, diff_pct="%+.1f" % (100 * (ca - paper) / paper),
                     lx="%.3f" % b["lx"][k], dmax="%.3f" % b["dmax"][k], ly="%.3f" % b["ly"][k],
                     nodes=m.get("n_nodes", ""), wall_s="%.0f" % wall(fold_dir),
                     source=os.path.relpath(fold_dir, HERE), note=m.get("message", "")))

keys = ["shape", "flow", "paper", "lamina", "diff_pct", "lx", "dmax", "ly", "nodes", "wall_s", "source", "note"]
with open(os.path.join(R, "summary.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
with open(os.path.join(R, "summary.md"), "w") as f:
    f.write("| shape | flow | paper Ca_c | lamina Ca_c (fold) | difference | lx at fold | dmax at fold | ly at fold | nodes | wall s |\n")
    f.write("|---|---|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        f.write("| {shape} | {flow} | {paper} | {lamina} | {diff_pct}% | {lx} | {dmax} | {ly} | {nodes} | {wall_s} |\n".format(**r))
print(open(os.path.join(R, "summary.md")).read())

# l-Ca curves, paper Fig. 5 (planar) and Fig. 12 (biaxial) type
colors = {"disc": "C0", "square": "C1", "rectangle": "C2"}
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
for ax, flow in zip(axes, ["planar", "biaxial"]):
    for shape, fl, paper, fold_dir, draws in CASES:
        if fl != flow:
            continue
        ca_fold = None
        mp = os.path.join(fold_dir, "manifest.json")
        if os.path.exists(mp) and json.load(open(mp)).get("folds"):
            ca_fold = json.load(open(mp))["folds"][0]["param"]
        pts = []
        for d in draws:
            b = branch(d)
            if b is not None:
                pts += list(zip(b["param"], b["lx"], b["dmax"], b["fold"]))
        if not pts:
            continue
        # order along the branch: lower branch (before the fold) by l
        pts.sort(key=lambda q: q[1])
        pts = np.array(pts)
        ca, lx, dm = pts[:, 0], pts[:, 1], pts[:, 2]
        if ca_fold is not None:
            lfold = pts[np.argmin(np.abs(ca - ca_fold)), 1]
            lo = lx <= lfold + 1e-9
        else:
            lo = np.ones_like(ca, bool)
        c = colors[shape]
        ax.plot(ca[lo], lx[lo], "-o", ms=3, color=c, label=f"{shape}: l_x (stable, compact)")
        ax.plot(ca[~lo], lx[~lo], "--", color=c, lw=1, label=f"{shape}: past the fold (unstable)")
        if np.nanmax(np.abs(dm - lx)) > 1e-3:
            ax.plot(ca[lo], dm[lo], ":", color=c, lw=1.2, label=f"{shape}: d_max")
        ax.axvline(paper, color=c, lw=0.8, alpha=0.6)
        if ca_fold is not None:
            ax.plot([ca_fold], [lfold], "x", color="k", ms=7)
    ax.set_xlabel("Ca")
    ax.set_ylabel("steady l")
    ax.set_ylim(0, 12)
    ax.set_title(f"neo-Hookean, {flow}: x = lamina fold, vertical line = paper Ca_c", fontsize=9)
    ax.legend(fontsize=6.5, loc="upper left")
fig.tight_layout()
fig.savefig(os.path.join(R, "l_ca.png"), dpi=130)
print("wrote", os.path.join(R, "l_ca.png"))

# --- stability: the rectangle's planar branch with eigenvalues (paper mesh) and its buckled branch
rb = os.path.join(R, "rectangle16_planar_eigs")
if os.path.exists(os.path.join(rb, "branch.csv")):
    b = branch(rb)
    m = json.load(open(os.path.join(rb, "manifest.json")))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for br, col, lab in [(0, "C2", "flat branch (z = 0)"), (1, "C4", "buckled branch (switched at the branch point)")]:
        s = (b["branch"] == br) & (b["branch_point"] == 0)
        ca, lx, lz, un = b["param"][s], b["lx"][s], b["lz"][s], b["unstable"][s]
        o = np.argsort(lx)
        ca, lx, lz, un = ca[o], lx[o], lz[o], un[o]
        axes[0].plot(ca, lx, "-", color=col, lw=0.8)
        axes[0].plot(ca[un == 0], lx[un == 0], "o", color=col, ms=4, label=lab + ": stable")
        axes[0].plot(ca[un > 0], lx[un > 0], "o", mfc="none", color=col, ms=4, label=lab + ": unstable")
        axes[1].plot(ca, lz, "o-", color=col, ms=3, lw=0.8, label=lab)
    for f in m["folds"]:
        axes[0].plot([f["param"]], [f["l"]], "kx", ms=8)
        axes[0].annotate("fold %.4f" % f["param"], (f["param"], f["l"]), fontsize=7, xytext=(-60, 8), textcoords="offset points")
    for bp in m["branch_points"]:
        axes[0].plot([bp["param"]], [bp["l"]], "k+", ms=9)
        axes[0].annotate("BP %.4f" % bp["param"], (bp["param"], bp["l"]), fontsize=7, xytext=(-62, -4 if bp["branch"] == 0 else 8), textcoords="offset points")
    axes[0].axvline(0.228, color="0.5", lw=0.8, ls=":")
    axes[0].text(0.2283, 2.3, "paper Ca_c 0.228", fontsize=7, color="0.4")
    axes[0].set_xlabel("Ca")
    axes[0].set_ylabel("l_x")
    axes[0].set_title("neo-Hookean rectangle, planar, 16 cells, 3 eigenvalues per point", fontsize=9)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[1].set_xlabel("Ca")
    axes[1].set_ylabel("l_z")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(R, "rectangle_buckling.png"), dpi=130)
    print("wrote rectangle_buckling.png")

    # two shapes: flat (unstable) and buckled (stable) near Ca = 0.22-0.23, from the run's frames
    npz = os.path.join(rb, "shapes.npz")
    W = os.environ.get("WORK", os.path.join(HERE, "..", "..", "runs", "critical-ca-shapes"))
    pvd = os.path.join(W, "rectangle16_planar_eigs", "sheet.pvd")
    rows_b = list(range(len(b["param"])))
    pick = {}
    if os.path.exists(pvd):
        sys.path.insert(0, os.path.join(HERE, "..", "common"))
        from postprocess_frames import read_vtp
        items = re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', open(pvd).read())
        files = {int(round(float(t))): f for t, f in items}
        want = {"flat": (0, 0.2188), "buckled": (1, 0.2306)}
        for key, (br, ca0) in want.items():
            cand = [i for i in rows_b if b["branch"][i] == br and b["branch_point"][i] == 0]
            i = min(cand, key=lambda i: abs(b["param"][i] - ca0))
            x, tri, _ = read_vtp(os.path.join(W, "rectangle16_planar_eigs", files[i]))
            pick[key] = (b["param"][i], x, tri)
        np.savez_compressed(npz, **{k + "_ca": v[0] for k, v in pick.items()}, **{k + "_x": v[1] for k, v in pick.items()},
                            **{k + "_tri": v[2] for k, v in pick.items()})
    elif os.path.exists(npz):
        d = np.load(npz)
        for k in ("flat", "buckled"):
            pick[k] = (float(d[k + "_ca"]), d[k + "_x"], d[k + "_tri"])
    if pick:
        fig, axes = plt.subplots(2, 2, figsize=(10, 4.5))
        for j, k in enumerate(("flat", "buckled")):
            ca, x, tri = pick[k]
            x = x - x.mean(0)
            axes[0, j].tripcolor(x[:, 0], x[:, 1], tri, x[:, 2], cmap="coolwarm", vmin=-0.2, vmax=0.2, shading="gouraud")
            axes[0, j].set_aspect("equal")
            axes[0, j].set_title("%s, Ca = %.4f (top view, colour = z)" % (k, ca), fontsize=8)
            axes[1, j].plot(x[:, 0], x[:, 2], ".", ms=0.8)
            axes[1, j].set_aspect("equal")
            axes[1, j].set_ylim(-0.4, 0.4)
            axes[1, j].set_xlabel("x (side view x-z)", fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(R, "rectangle_buckled_shape.png"), dpi=130)
        print("wrote rectangle_buckled_shape.png")
