#!/usr/bin/env python3
"""Paper Fig. 6 (stretched steady states, Yeoh c = 5e-5): table of each shape's time-stepped and
Newton-polished steady state (l, lx, dmax, ly, lz, mirror asymmetries, rightmost eigenvalues) as
results/summary.csv, and a top view (x-y) of the three final shapes as results/shapes.png."""
import csv
import json
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "common"))
import post  # noqa: E402  (installs numpy/matplotlib when missing)

import numpy as np  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RES = os.path.join(HERE, "results")
CASES = [("disc", 0.35), ("square", 0.22), ("rectangle", 0.24)]


def read_vtp(path):
    """Points and triangles of an ASCII VTK PolyData file written by lamina."""
    txt = open(path).read()

    def array(name):
        m = re.search(r'Name="%s"[^>]*>(.*?)</DataArray>' % name, txt, re.S)
        return np.array(m.group(1).split(), dtype=float)

    pts = re.search(r"<Points>.*?<DataArray[^>]*>(.*?)</DataArray>", txt, re.S)
    x = np.array(pts.group(1).split(), dtype=float).reshape(-1, 3)
    conn = array("connectivity").astype(int).reshape(-1, 3)
    return x, conn


def main():
    rows = []
    fig, axes = plt.subplots(3, 1, figsize=(11, 7.5))
    for ax, (name, ca) in zip(axes, CASES):
        d = os.path.join(RES, name)
        if not os.path.isdir(d):
            continue
        obs = post.read_observables(d)
        run = json.load(open(os.path.join(d, "manifest.json")))
        st = json.load(open(os.path.join(d, "steady_manifest.json")))
        last = st.get("last", {})
        eig = st.get("eigenvalues", {})
        vals = eig.get("values", [])
        row = {
            "shape": name,
            "ca": ca,
            "run_outcome": run.get("outcome"),
            "run_t_end": obs["t"][-1],
            "run_l": obs["l"][-1],
            "steady_outcome": st.get("outcome"),
            "steady_residual": st.get("residual"),
            "l": last.get("l"),
            "lx": last.get("lx"),
            "dmax": last.get("dmax"),
            "ly": last.get("ly"),
            "lz": last.get("lz"),
            "mirror_x": last.get("mirror_x"),
            "mirror_y": last.get("mirror_y"),
            "mirror_z": last.get("mirror_z"),
            "unstable": eig.get("unstable"),
            "eigs": " ".join("%.4g%s" % (v["re"], "(z)" if v.get("out_of_plane", 0) > 0.5 else "") for v in vals),
            "run_wall_s": run.get("wall_time_s"),
        }
        rows.append(row)
        x, tri = read_vtp(os.path.join(d, "final.vtp"))
        ax.triplot(x[:, 0], x[:, 1], tri, lw=0.3, color="k")
        ax.set_aspect("equal")
        ax.set_title("%s, Ca = %.2f: l = %.3f, mirror_y = %.1e, lz = %.1e" % (name, ca, row["l"] or float("nan"), row["mirror_y"] or 0, row["lz"] or 0), fontsize=10)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    fig.suptitle("Stretched steady states, Yeoh c = 5e-5, planar extension (paper Fig. 6)")
    fig.tight_layout()
    fig.savefig(os.path.join(RES, "shapes.png"), dpi=110)
    with open(os.path.join(RES, "summary.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        print(r)


if __name__ == "__main__":
    main()
