"""Compact steady shapes (paper Figs. 4 and 11): table of extents and a top/side-view figure.

Reads the `lamina steady` folders in $WORK (default runs/compact-shapes): the last frame of
sheet.pvd (the Newton state) and observables.csv; stores the final positions and triangles of
each state in results/<case>/state.npz (so the figure can be redrawn without the run folders),
writes results/summary.csv, results/summary.md and results/shapes.png."""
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
from matplotlib.collections import PolyCollection  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "common"))
from post import read_observables  # noqa: E402
from postprocess_frames import frames  # noqa: E402

R = os.path.join(HERE, "results")
W = os.environ.get("WORK", os.path.join(HERE, "..", "..", "runs", "compact-shapes"))
CASES = [("disc_planar", 0.1), ("square_planar", 0.1), ("rectangle_planar", 0.1),
         ("disc_biaxial", 0.2), ("square_biaxial", 0.2), ("rectangle_biaxial", 0.2)]


def wall(txt):
    if os.path.exists(txt):
        m = re.search(r"wall_s=([0-9.]+)", open(txt).read())
        if m:
            return float(m.group(1))
    return float("nan")


def state(name):
    """(x, tri) of the final state: from the run folder, else from results/<name>/state.npz."""
    npz = os.path.join(R, name, "state.npz")
    fr = frames(os.path.join(W, name))
    if fr:
        _, x, tri = fr[-1]
        os.makedirs(os.path.dirname(npz), exist_ok=True)
        np.savez_compressed(npz, x=x, tri=tri)
        return x, tri
    if os.path.exists(npz):
        d = np.load(npz)
        return d["x"], d["tri"]
    return None, None


rows, shapes = [], {}
for name, ca in CASES:
    x, tri = state(name)
    if x is None:
        continue
    shapes[name] = (x, tri)
    rd = os.path.join(R, name)
    obs = read_observables(rd if os.path.exists(os.path.join(rd, "observables.csv")) else os.path.join(W, name))
    last = {k: v[-1] for k, v in obs.items()}
    man = json.load(open(os.path.join(rd, "manifest.json")))
    ev = ""
    ep = os.path.join(R, "eigs_" + name, "eigenvalues.csv")
    if os.path.exists(ep):
        with open(ep) as f:
            er = list(csv.DictReader(f))
        ev = "; ".join("%+.5f%s" % (float(r.get("re", r.get("eig_re", "nan"))),
                                    ("%+.4fi" % float(r.get("im", 0) or 0)) if float(r.get("im", 0) or 0) else "")
                       for r in er)
    rows.append(dict(case=name, ca=ca, nodes=len(x), l=last["l"], lx=last["lx"], ly=last["ly"],
                     lz=last["lz"], dmax=last["dmax"], area_ratio=last["area_ratio"],
                     theta=last["theta"], mirror_y=last["mirror_y"],
                     flat="yes" if last["lz"] < 1e-6 else "no (lz = %.2e)" % last["lz"],
                     newton=man.get("newton_steps", man.get("steps", "")),
                     residual=man.get("residual", ""), eigs=ev,
                     wall_s=wall(os.path.join(rd, name + ".txt"))))

keys = ["case", "ca", "nodes", "l", "lx", "ly", "lz", "dmax", "area_ratio", "theta", "mirror_y", "flat",
        "newton", "residual", "eigs", "wall_s"]
with open(os.path.join(R, "summary.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
with open(os.path.join(R, "summary.md"), "w") as f:
    f.write("| case | Ca | nodes | l (= lx) | ly | lz | dmax | area / rest | flat | wall s |\n|---|---|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        f.write("| {case} | {ca} | {nodes} | {lx:.4f} | {ly:.4f} | {lz:.2e} | {dmax:.4f} | {area_ratio:.4f} | {flat} | {wall_s:.0f} |\n".format(**r))
print(open(os.path.join(R, "summary.md")).read())

# time-stepped cross-check
rp = os.path.join(W, "run_rectangle_planar")
if os.path.exists(os.path.join(rp, "observables.csv")) or os.path.exists(os.path.join(R, "run_rectangle_planar", "observables.csv")):
    src = rp if os.path.exists(os.path.join(rp, "observables.csv")) else os.path.join(R, "run_rectangle_planar")
    o = read_observables(src)
    if src == rp:
        from post import thin_copy
        thin_copy(rp, os.path.join(R, "run_rectangle_planar", "observables.csv"))
    nr = [r for r in rows if r["case"] == "rectangle_planar"]
    with open(os.path.join(R, "run_crosscheck.md"), "w") as f:
        f.write("| quantity | lamina run (t = %.2f) | lamina steady | relative difference |\n|---|---|---|---|\n" % o["t"][-1])
        for k in ["lx", "ly", "dmax", "area_ratio"]:
            a = o[k][-1]
            b = nr[0][k] if nr else float("nan")
            f.write("| %s | %.6f | %.6f | %.1e |\n" % (k, a, b, abs(a - b) / abs(b)))
    print(open(os.path.join(R, "run_crosscheck.md")).read())

# figure: top view (x-y) and side view (x-z) of each state
if shapes:
    fig, axes = plt.subplots(2, 6, figsize=(16, 4.6), gridspec_kw={"height_ratios": [3, 1]})
    for j, (name, ca) in enumerate(CASES):
        if name not in shapes:
            axes[0, j].axis("off")
            axes[1, j].axis("off")
            continue
        x, tri = shapes[name]
        x = x - x.mean(0)
        ax = axes[0, j]
        ax.add_collection(PolyCollection(x[tri][:, :, :2], facecolor="#9ecae1", edgecolor="#3182bd", lw=0.15))
        ax.set_aspect("equal")
        ax.set_xlim(-2.6, 2.6)
        ax.set_ylim(-2.0, 2.0)
        ax.set_title("%s, Ca = %g" % (name.replace("_", " "), ca), fontsize=9)
        ax.plot([-2.4, -1.4], [-1.8, -1.8], "k-", lw=2)
        ax.text(-1.9, -1.7, "1", ha="center", fontsize=7)
        ax.tick_params(labelsize=7)
        ax2 = axes[1, j]
        ax2.plot(x[:, 0], x[:, 2], ".", ms=0.8, color="#3182bd")
        ax2.set_xlim(-2.6, 2.6)
        ax2.set_ylim(-0.3, 0.3)
        ax2.set_xlabel("x (side view: z)", fontsize=7)
        ax2.tick_params(labelsize=7)
    fig.suptitle("lamina: neo-Hookean compact steady states, K_B = 1e-3 (top: x-y; bottom: x-z)", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(R, "shapes.png"), dpi=130)
    print("wrote shapes.png")
