"""The disc's flip from the x-z plane into the x-y plane (paper Fig. 3): normal angle, tilt, l,
lz and wrinkle amplitude against time, the flip time, and snapshots.

Reads the `lamina run` folders in $WORK (default runs/flip); writes a thinned observables copy to
results/<case>/observables.csv, results/summary.csv, results/flip.png (time series) and
results/snapshots.png (frames, when the run folder is there)."""
import csv
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "common"))
from post import read_observables, thin_copy, read_manifest  # noqa: E402
import numpy as np  # noqa: E402
import matplotlib  # noqa: E402
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from postprocess_frames import frames  # noqa: E402

R = os.path.join(HERE, "results")
W = os.environ.get("WORK", os.path.join(HERE, "..", "..", "runs", "flip"))
CASES = [d for d in sorted(os.listdir(R)) if os.path.isdir(os.path.join(R, d)) and d.startswith("xz_")]


def crossing(t, y, level):
    """First time y falls through level (linear interpolation), nan if never."""
    for i in range(1, len(y)):
        if y[i - 1] > level >= y[i]:
            return t[i - 1] + (level - y[i - 1]) * (t[i] - t[i - 1]) / (y[i] - y[i - 1])
    return float("nan")


rows = []
fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
for name in CASES:
    rd, wd = os.path.join(R, name), os.path.join(W, name)
    if os.path.exists(os.path.join(wd, "observables.csv")):
        thin_copy(wd, os.path.join(rd, "observables.csv"), max_rows=800)
    if not os.path.exists(os.path.join(rd, "observables.csv")):
        continue
    o = read_observables(rd)
    m = read_manifest(rd)
    t, na = o["t"], o["normal_angle"]
    t45, t10, t1 = crossing(t, na, 45.0), crossing(t, na, 10.0), crossing(t, na, 1.0)
    k = int(np.argmax(o["deflection"]))
    rows.append(dict(case=name, outcome=m.get("outcome", ""), t_end=t[-1], normal_angle_start=na[0],
                     t_normal_45=t45, t_normal_10=t10, t_normal_1=t1, normal_angle_end=na[-1],
                     max_deflection=o["deflection"][k], t_max_deflection=t[k], lz_end=o["lz"][-1],
                     l_end=o["l"][-1], ly_end=o["ly"][-1], min_ly=np.min(o["ly"]),
                     wall_s=m.get("wall_time_total_s", m.get("wall_time_s", ""))))
    axes[0, 0].plot(t, na, label=name)
    axes[0, 1].plot(t, o["tilt"], label=name)
    axes[1, 0].plot(t, o["lx"], label=name + ": l_x")
    axes[1, 0].plot(t, o["ly"], "--", label=name + ": l_y")
    axes[1, 0].plot(t, o["lz"], ":", label=name + ": l_z")
    axes[1, 1].semilogy(t, np.maximum(o["deflection"], 1e-12), label=name)
axes[0, 0].set_ylabel("normal angle from z (deg)")
axes[0, 1].set_ylabel("tilt of the major axis (deg)")
axes[1, 0].set_ylabel("extents")
axes[1, 1].set_ylabel("deflection (wrinkle amplitude)")
for a in axes[1]:
    a.set_xlabel("t (strain units)")
for a in axes.flat:
    a.legend(fontsize=7)
fig.suptitle("disc started near the x-z plane, planar extension, Ca = 0.2, K_B = 1e-3 (lamina)")
fig.tight_layout()
fig.savefig(os.path.join(R, "flip.png"), dpi=120)

keys = list(rows[0].keys()) if rows else []
with open(os.path.join(R, "summary.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
for r in rows:
    print(r)

# snapshots of the first case with frames
for name in CASES:
    fr = frames(os.path.join(W, name))
    if not fr:
        continue
    tf = np.array([f[0] for f in fr])
    want = [0, 1, 2, 4, 6, 8, 10, 15, 20, tf[-1]] if tf[-1] < 30 else [0, 2, 4, 5, 6, 8, 12, 20, 30, 40, 60, 80, tf[-1]]
    pick = sorted(set(int(np.argmin(np.abs(tf - w))) for w in want))
    fig, axes = plt.subplots(2, len(pick), figsize=(1.7 * len(pick), 3.6))
    for j, i in enumerate(pick):
        t, x, tri = fr[i]
        x = x - x.mean(0)
        axes[0, j].plot(x[:, 0], x[:, 1], ".", ms=0.5)
        axes[1, j].plot(x[:, 0], x[:, 2], ".", ms=0.5)
        for a in (axes[0, j], axes[1, j]):
            a.set_aspect("equal")
            a.set_xlim(-2.5, 2.5)
            a.set_ylim(-1.6, 1.6)
            a.tick_params(labelsize=5)
        axes[0, j].set_title("t = %.1f" % t, fontsize=7)
    axes[0, 0].set_ylabel("y (top view)", fontsize=7)
    axes[1, 0].set_ylabel("z (side view)", fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(R, "snapshots_%s.png" % name), dpi=130)
    plt.close(fig)
