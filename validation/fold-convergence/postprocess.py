#!/usr/bin/env python3
"""Mesh convergence of the neo-Hookean disc's Ca_c fold: table, observed order and Richardson
extrapolation from results/r*/manifest.json (plain Python). h = 1 / rings (the disc's radius is
1 and the rings are evenly spaced, so the edge length scales like h)."""
import csv
import glob
import json
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from orders import observed_order  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
RES = os.path.join(HERE, "results")


def order3(h, c):
    """p with (c1 - c2) / (c2 - c3) = (h1^p - h2^p) / (h2^p - h3^p), by bisection; nan if none."""
    p = observed_order(h, c, 0.05, 8.0)
    return float("nan") if p is None else p


def richardson(h, c, p):
    """C* from the two finest values: c3 + (c3 - c2) / ((h2 / h3)^p - 1)."""
    return c[-1] + (c[-1] - c[-2]) / ((h[-2] / h[-1]) ** p - 1.0)


def lsq(h, c, p):
    """Least-squares C* + A h^p; returns (C*, A, rms residual)."""
    x = [v ** p for v in h]
    n = len(x)
    mx, mc = sum(x) / n, sum(c) / n
    a = sum((xi - mx) * (ci - mc) for xi, ci in zip(x, c)) / sum((xi - mx) ** 2 for xi in x)
    c0 = mc - a * mx
    rms = math.sqrt(sum((c0 + a * xi - ci) ** 2 for xi, ci in zip(x, c)) / n)
    return c0, a, rms


def main():
    rows = []
    for d in glob.glob(os.path.join(RES, "r[0-9]*")):
        m = json.load(open(os.path.join(d, "manifest.json")))
        rings = int(os.path.basename(d)[1:])
        if not m["folds"]:
            print(f"{d}: no fold ({m['message']})")
            continue
        fo = m["folds"][0]
        rows.append({"rings": rings, "nodes": m["n_nodes"], "ca_c": fo["param"], "l_fold": fo["l"],
                     "points": m["points"], "wall_s": m["wall_time_s"], "threads": m["threads"]})
    rows.sort(key=lambda r: r["rings"])
    h = [1.0 / r["rings"] for r in rows]
    c = [r["ca_c"] for r in rows]
    print("rings nodes Ca_c l_fold points wall_s")
    for r in rows:
        print(f"{r['rings']:5d} {r['nodes']:5d} {r['ca_c']:.7f} {r['l_fold']:.4f} {r['points']:3d} {r['wall_s']:.0f}")
    out = {"table": rows}
    if len(rows) >= 3:
        trip = []
        for k in range(len(rows) - 2):
            p = order3(h[k:k + 3], c[k:k + 3])
            cs = richardson(h[k:k + 3], c[k:k + 3], p) if p == p else float("nan")
            trip.append({"rings": [rows[k + i]["rings"] for i in range(3)], "order": p, "ca_c_extrapolated": cs})
            print(f"rings {trip[-1]['rings']}: observed order p = {p:.3f}, Richardson Ca_c = {cs:.7f}")
        out["triples"] = trip
        best = trip[-1]
        # least squares on all points with p free (grid), for a second opinion
        grid = [0.01 + 0.01 * i for i in range(450)]
        fits = [(lsq(h, c, p)[2], p) for p in grid]
        rms, pbest = min(fits)
        c0, a, _ = lsq(h, c, pbest)
        out["lsq_all"] = {"order": pbest, "ca_c": c0, "A": a, "rms": rms}
        print(f"least squares on all {len(rows)} meshes: p = {pbest:.2f}, Ca_c = {c0:.7f}, rms {rms:.2e}")
        if not (0.5 <= best["order"] <= 4.0):
            print(f"observed order {best['order']:.3f} outside [0.5, 4]: no asymptotic power-law range, "
                  "no Richardson estimate")
            out["estimate"] = None
            json.dump(out, open(os.path.join(RES, "convergence.json"), "w"), indent=1)
            with open(os.path.join(RES, "convergence.csv"), "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
                w.writeheader()
                w.writerows(rows)
            return
        ests = [t["ca_c_extrapolated"] for t in trip if t["ca_c_extrapolated"] == t["ca_c_extrapolated"]]
        err = max(abs(best["ca_c_extrapolated"] - c[-1]), max(ests) - min(ests) if len(ests) > 1 else 0.0,
                  abs(best["ca_c_extrapolated"] - c0))
        out["estimate"] = {"ca_c": best["ca_c_extrapolated"], "error_bar": err,
                           "rule": "max(|Richardson - finest|, spread of the triples' Richardson values, |Richardson - least squares|)"}
        print(f"estimate: Ca_c = {best['ca_c_extrapolated']:.6f} +- {err:.1e}")
        for r in rows:
            r["diff_from_extrapolated"] = r["ca_c"] - best["ca_c_extrapolated"]
    json.dump(out, open(os.path.join(RES, "convergence.json"), "w"), indent=1)
    with open(os.path.join(RES, "convergence.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
