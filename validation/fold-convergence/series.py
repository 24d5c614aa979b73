#!/usr/bin/env python3
"""Every fold-convergence series in results/ (plain Python): per series, the folds Ca_c and the
extent l at the fold against the resolution, observed orders and Richardson values for each
triplet of consecutive resolutions (validation/common/orders.py; h = 1 / resolution: rings for the
disc, cells for the square and the rectangle).

Series (from the case names of run.sh): `r<N>` the disc under the blob rule (kappa l_min = 2.1842),
`k<kappa>-r<N>` the disc at that fixed kappa, `<shape>-r<N>` and `<shape>-k<kappa>-r<N>` the same
for the square and the rectangle. A fixed-kappa series also takes the blob-rule case of the same
shape whose kappa equals its own (the resolution where the rule gives that kappa).

Writes results/series.csv (one row per case and series), results/series_orders.csv (one row per
triplet and quantity) and prints both as markdown tables."""
import csv
import json
import os
import re
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from orders import observed_order  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
RES = os.path.join(HERE, "results")
NAME = re.compile(r"^(?:(square|rectangle)-)?(?:k([0-9.]+)-)?r([0-9]+)$")


def cases():
    out = []
    for d in sorted(os.listdir(RES)):
        m = NAME.match(d)
        f = os.path.join(RES, d, "manifest.json")
        if not m or not os.path.isfile(f):
            continue
        man = json.load(open(f))
        if man["folds"]:
            fo = man["folds"][0]
        else:
            # a run killed after its fold keeps its points in branch.csv (the manifest is written
            # at the end): the located fold is the row with fold = 1
            rows = list(csv.DictReader(open(os.path.join(RES, d, "branch.csv"))))
            fr = [r for r in rows if r["fold"] == "1"]
            if not fr:
                print(f"{d}: no fold ({man.get('message', man['status'])})", file=sys.stderr)
                continue
            fo = {"param": float(fr[0]["param"]), "l": float(fr[0]["l"])}
            man["points"] = len(rows)
        out.append({"case": d, "shape": m.group(1) or "disc", "fixed_kappa": m.group(2) is not None,
                    "resolution": int(m.group(3)), "nodes": man["n_nodes"],
                    "kappa": man["scene"]["hydro"]["kappa"], "ca_c": fo["param"], "l_fold": fo["l"],
                    "points": man["points"], "mobility_applications": man.get("mobility_applications", ""),
                    "wall_s": man["wall_time_s"], "status": man.get("status", "")})
    return out


def series_of(all_cases):
    groups = {}
    for c in all_cases:
        key = (c["shape"], f"kappa = {c['kappa']:g}" if c["fixed_kappa"] else "kappa l_min = 2.1842")
        groups.setdefault(key, []).append(c)
    for (shape, name), rows in groups.items():
        if name.startswith("kappa ="):
            k = rows[0]["kappa"]
            for c in all_cases:
                if c["shape"] == shape and not c["fixed_kappa"] and abs(c["kappa"] - k) < 1e-6 * k:
                    rows.append(c)
        rows.sort(key=lambda r: r["resolution"])
    return groups


def main():
    groups = series_of(cases())
    rows, orders = [], []
    for (shape, name), cs in sorted(groups.items()):
        for c in cs:
            rows.append(dict(series=f"{shape}, {name}", **c))
        h = [1.0 / c["resolution"] for c in cs]
        for k in range(len(cs) - 2):
            for q in ("ca_c", "l_fold"):
                v = [cs[k + i][q] for i in range(3)]
                p = observed_order(h[k:k + 3], v, 0.05, 8.0)
                rich = v[2] + (v[2] - v[1]) / ((h[k + 1] / h[k + 2]) ** p - 1.0) if p is not None else None
                orders.append({"series": f"{shape}, {name}", "quantity": q,
                               "resolutions": "/".join(str(cs[k + i]["resolution"]) for i in range(3)),
                               "order": p, "richardson": rich,
                               "error_bar": abs(rich - v[2]) if rich is not None else None})
    with open(os.path.join(RES, "series.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(RES, "series_orders.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(orders[0].keys()) if orders else ["series"])
        w.writeheader()
        w.writerows(orders)
    print("| series | resolution | nodes | kappa h | Ca_c (fold) | l at the fold | points | wall s | status |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['series']} | {r['resolution']} | {r['nodes']} | {r['kappa'] / r['resolution'] * (2 if r['shape'] == 'square' else 1):.2f} "
              f"| {r['ca_c']:.7f} | {r['l_fold']:.4f} | {r['points']} | {r['wall_s']:.0f} | {r['status']} |")
    print()
    print("| series | quantity | resolutions | observed order | Richardson | error bar abs(R - finest) |")
    print("|---|---|---|---|---|---|")
    for o in orders:
        f = (lambda v, fmt: "" if v is None else format(v, fmt))
        print(f"| {o['series']} | {o['quantity']} | {o['resolutions']} | {f(o['order'], '.2f') or 'not monotone'} "
              f"| {f(o['richardson'], '.5f')} | {f(o['error_bar'], '.1e')} |")


if __name__ == "__main__":
    main()
