#!/usr/bin/env python3
"""The fold curves of results/<case>/fold_curve.csv beside the fold pairs of the one-parameter
continuations (../yeoh-phase-diagram, ../square-bistability, ../biaxial-bistability): each published fold pair's c, and
the fold curve's two sides interpolated (linearly between its points) at that c; and the cusp.
Usage: python3 validation/fold-curves/compare.py [case ...]"""
import csv, json, os, sys

HERE = os.path.dirname(os.path.abspath(__file__))
# (c, Ca_c, Ca_s) from the folders named
PUBLISHED = {
    "disc": [(5e-5, 0.3435704, 0.3377175), (7e-5, 0.3455422, 0.3449499)],  # ../yeoh-phase-diagram
    "square": [(1e-4, 0.2155747, 0.2050466), (2e-4, 0.2166349, 0.2144319)],  # ../square-bistability
    # ../biaxial-bistability (phase diagram)
    "biaxial-disc": [(4e-4, 0.3971814, 0.3931314), (5e-4, 0.3993103, 0.3989927)],
    "biaxial-rect": [(1.5e-5, 0.3983017, 0.3973766), (1.75e-5, 0.3989054, 0.3988146)],
}


def sides(rows, c):
    """The fold curve's Ca where it crosses c, in order along the curve."""
    out = []
    for a, b in zip(rows, rows[1:]):
        if (a[0] - c) * (b[0] - c) <= 0 and a[0] != b[0]:
            out.append(a[1] + (b[1] - a[1]) * (c - a[0]) / (b[0] - a[0]))
    return out


for case in sys.argv[1:] or ["disc", "square", "biaxial-disc", "biaxial-rect"]:
    d = os.path.join(HERE, "results", case)
    if not os.path.exists(os.path.join(d, "fold_curve.csv")):
        print(f"{case}: no results")
        continue
    with open(os.path.join(d, "fold_curve.csv")) as f:
        r = csv.reader(f)
        next(r)
        rows = [(float(x[0]), float(x[1]), float(x[2]), x[10] == "1") for x in r]
    m = json.load(open(os.path.join(d, "manifest.json")))
    curve = [x for x in rows if not x[3]]
    print(f"{case}: {len(curve)} points, status {m['status']}: {m['message']}")
    for c in m["cusps"]:
        print(f"  cusp: c* = {c['param2']:.6e} (bracket {c['bracket2'][0]:.6e} .. {c['bracket2'][1]:.6e}), "
              f"Ca = {c['param']:.7f}, l = {c['l']:.4f}, kappa {c['kappa']:.2e}, {c['trials']} trials")
    for c, hi, lo in PUBLISHED.get(case, []):
        s = sides(curve, c)
        print(f"  c = {c:g}: published folds {hi:.7f} / {lo:.7f}; fold curve " + " / ".join(f"{v:.7f}" for v in s))
