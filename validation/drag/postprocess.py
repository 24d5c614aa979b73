#!/usr/bin/env python3
"""The rigid-disc drag series of run.sh (plain Python): for the blob-rule series a least-squares
power law |error| = C h^p (h = 1 / rings) against the exact drags; for each fixed-blob series the
observed order of each triplet of consecutive meshes (validation/common/orders.py) and its
Richardson value, the drag of the regularized disc at that blob. The blob's share of the rule
series' error at the resolution where the rule gives the fixed kappa is then Richardson - exact,
the mesh's share drag - Richardson. Prints markdown (run.sh writes it to summary.md)."""
import csv
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "common"))
from orders import observed_order  # noqa: E402

EXACT = {"broadside": 16.0, "edgewise": 32.0 / 3.0}


def read(name):
    p = os.path.join(HERE, name)
    if not os.path.isfile(p):
        return None
    return [{k: v for k, v in r.items()} for r in csv.DictReader(open(p))]


def fit(h, e):
    """Least squares of log|e| = log C + p log h: (p, C)."""
    x = [math.log(v) for v in h]
    y = [math.log(abs(v)) for v in e]
    n = len(x)
    mx, my = sum(x) / n, sum(y) / n
    p = sum((a - mx) * (b - my) for a, b in zip(x, y)) / sum((a - mx) ** 2 for a in x)
    return p, math.exp(my - p * mx)


def main():
    rule = read("rule.csv")
    if rule:
        print("## Blob rule (kappa l_min = 2.1842): error against the exact drags\n")
        print("| rings | nodes | kappa | broadside | error | order | edgewise | error | order | residuals | wall s |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rule:
            print(f"| {r['resolution']} | {r['nodes']} | {float(r['kappa']):.4f} | {float(r['broadside']):.6f} "
                  f"| {100 * float(r['broadside_rel_err']):+.3f}% | {r['broadside_order'] and format(float(r['broadside_order']), '.2f')} "
                  f"| {float(r['edgewise']):.6f} | {100 * float(r['edgewise_rel_err']):+.3f}% "
                  f"| {r['edgewise_order'] and format(float(r['edgewise_order']), '.2f')} "
                  f"| {float(r['residual_broadside']):.0e}, {float(r['residual_edgewise']):.0e} | {float(r['wall_s']):.1f} |")
        print()
        for lo, hi in ((10, 40), (10, 56), (20, 56)):
            sel = [r for r in rule if lo <= int(r["resolution"]) <= hi]
            if len(sel) < 2 or int(sel[-1]["resolution"]) != hi:
                continue
            h = [1.0 / int(r["resolution"]) for r in sel]
            for q in ("broadside", "edgewise"):
                p, c = fit(h, [float(r[f"{q}_rel_err"]) for r in sel])
                print(f"- {q}, {lo}-{hi} rings: |error| = {c:.3f} h^{p:.2f} (least squares on log |error|)")
        print()
    for name in ("kfix43.684.csv", "kfix21.842.csv"):
        rows = read(name)
        if not rows:
            continue
        kappa = float(rows[0]["kappa"])
        print(f"## Fixed blob, kappa = {kappa:g}\n")
        print("| rings | kappa h | broadside | error vs exact | edgewise | error vs exact | residuals |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['resolution']} | {float(r['kappa_lmin']):.2f} | {float(r['broadside']):.6f} "
                  f"| {100 * float(r['broadside_rel_err']):+.3f}% | {float(r['edgewise']):.6f} "
                  f"| {100 * float(r['edgewise_rel_err']):+.3f}% "
                  f"| {float(r['residual_broadside']):.0e}, {float(r['residual_edgewise']):.0e} |")
        print()
        print("| drag | rings | observed order | Richardson (regularized disc at this blob) | error bar abs(R - finest) | R vs exact |")
        print("|---|---|---|---|---|---|")
        h = [1.0 / int(r["resolution"]) for r in rows]
        best = {}
        for q in ("broadside", "edgewise"):
            v = [float(r[q]) for r in rows]
            for k in range(len(rows) - 2):
                p = observed_order(h[k:k + 3], v[k:k + 3], 0.05, 8.0)
                trip = "/".join(rows[k + i]["resolution"] for i in range(3))
                if p is None:
                    print(f"| {q} | {trip} | not monotone | | | |")
                    continue
                rich = v[k + 2] + (v[k + 2] - v[k + 1]) / ((h[k + 1] / h[k + 2]) ** p - 1.0)
                best[q] = (rich, abs(rich - v[k + 2]), trip)
                print(f"| {q} | {trip} | {p:.2f} | {rich:.5f} | {abs(rich - v[k + 2]):.1e} "
                      f"| {100 * (rich / EXACT[q] - 1):+.2f}% |")
        print()
        # the rule mesh with this kappa: rings = kappa / 2.1842
        n = round(kappa / 2.1842)
        at = [r for r in (rule or []) if int(r["resolution"]) == n]
        if at and best:
            for q, (rich, bar, trip) in best.items():
                d = float(at[0][q])
                print(f"- {q} at {n} rings under the rule (kappa = {kappa:g}): error {100 * (d / EXACT[q] - 1):+.2f}% = "
                      f"mesh {100 * (d - rich) / EXACT[q]:+.2f}% (drag - Richardson) + blob "
                      f"{100 * (rich / EXACT[q] - 1):+.2f}% (Richardson - exact), Richardson from {trip} rings "
                      f"(+- {100 * bar / EXACT[q]:.2f}%)")
            print()


if __name__ == "__main__":
    main()
