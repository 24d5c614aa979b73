#!/usr/bin/env python3
"""Yeoh disc S-curve: the branches between the folds of results/c2e-5/branch.csv, the number of
unstable eigenvalues on each (all, and in-plane only), l at Ca = 0.33 on each branch, and a plot
(results/s-curve.svg) with the c = 1e-4 branch and the time-stepped states of
validation/bistability. Plain Python (no numpy)."""
import csv
import json
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))
RES = os.path.join(HERE, "results")


def load(name):
    d = os.path.join(RES, name)
    rows = list(csv.DictReader(open(os.path.join(d, "branch.csv"))))
    man = json.load(open(os.path.join(d, "manifest.json")))
    return rows, man


def f(v):
    return float(v) if v not in ("", None) else None


def segments(rows):
    """Split at the located folds (rows with fold = 1 end one segment and start the next)."""
    segs, cur = [], []
    for r in rows:
        cur.append(r)
        if r["fold"] == "1":
            segs.append(cur)
            cur = [r]
    segs.append(cur)
    return segs


def interp(seg, ca):
    pts = [(f(r["param"]), f(r["l"])) for r in seg]
    for (a, la), (b, lb) in zip(pts, pts[1:]):
        if (a - ca) * (b - ca) <= 0 and a != b:
            return la + (lb - la) * (ca - a) / (b - a)
    return None


def svg(series, markers, path, title):
    W, H, m = 720, 480, 60
    xs = [p[0] for s in series for p in s["pts"]] + [p[0] for p in markers]
    ys = [p[1] for s in series for p in s["pts"]] + [p[1] for p in markers]
    x0, y0, y1 = 0.2, 0.0, max(ys) * 1.05
    x1 = max(0.45, math.ceil(max(xs) / 0.05 - 1e-9) * 0.05)
    X = lambda x: m + (x - x0) / (x1 - x0) * (W - 2 * m)  # noqa: E731
    Y = lambda y: H - m - (y - y0) / (y1 - y0) * (H - 2 * m)  # noqa: E731
    o = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
         f'<rect width="{W}" height="{H}" fill="white"/>',
         f'<text x="{W/2}" y="20" text-anchor="middle" font-size="14">{title}</text>',
         f'<rect x="{m}" y="{m}" width="{W-2*m}" height="{H-2*m}" fill="none" stroke="black"/>']
    for k in range(int(round((x1 - x0) / 0.05)) + 1):
        x = x0 + k * 0.05
        o.append(f'<text x="{X(x):.1f}" y="{H-m+16}" text-anchor="middle">{x:.2f}</text>')
    step = 2 if y1 < 24 else 5
    y = 0
    while y <= y1:
        o.append(f'<text x="{m-6}" y="{Y(y)+4:.1f}" text-anchor="end">{y}</text>')
        y += step
    o.append(f'<text x="{W/2}" y="{H-18}" text-anchor="middle">Ca</text>')
    o.append(f'<text x="16" y="{H/2}" transform="rotate(-90 16 {H/2})" text-anchor="middle">l (extent along x)</text>')
    ly = m + 14
    for s in series:
        d = " ".join(f"{X(x):.1f},{Y(y):.1f}" for x, y in s["pts"])
        dash = ' stroke-dasharray="6,4"' if s.get("dashed") else ""
        o.append(f'<polyline points="{d}" fill="none" stroke="{s["color"]}" stroke-width="2"{dash}/>')
        if s.get("label"):
            o.append(f'<line x1="{m+10}" y1="{ly}" x2="{m+40}" y2="{ly}" stroke="{s["color"]}" stroke-width="2"{dash}/>'
                     f'<text x="{m+46}" y="{ly+4}">{s["label"]}</text>')
            ly += 16
    for x, y, col, lab in markers:
        o.append(f'<circle cx="{X(x):.1f}" cy="{Y(y):.1f}" r="5" fill="none" stroke="{col}" stroke-width="2"/>')
        if lab:
            o.append(f'<circle cx="{m+25}" cy="{ly}" r="5" fill="none" stroke="{col}" stroke-width="2"/>'
                     f'<text x="{m+46}" y="{ly+4}">{lab}</text>')
            ly += 16
    o.append("</svg>")
    open(path, "w").write("\n".join(o))


def branch_table(name, label, out, series, color, dash_middle):
    rows, man = load(name)
    print(f"{name}: {len(rows)} points, folds {[round(x['param'], 7) for x in man['folds']]}, "
          f"{man['message']}, wall {man['wall_time_s']:.0f} s, {man['n_nodes']} nodes")
    names = ["compact (lower)", "middle", "stretched (upper)"]
    segs = segments(rows)
    for k, seg in enumerate(segs):
        cas = [f(r["param"]) for r in seg]
        ls = [f(r["l"]) for r in seg]
        inner = [r for r in seg if r["fold"] != "1"]
        cnt = {}
        for col in ("unstable", "unstable_in_plane", "unstable_shape"):
            vals = sorted({r[col] for r in inner if r.get(col, "") != ""})
            cnt[col] = "/".join(vals)
        l33 = interp(seg, 0.33)
        nm = names[k] if (k < 3 and len(segs) == 3) else (f"segment {k}" if len(segs) > 1 else "single")
        out.append({"run": name, "nodes": man["n_nodes"], "branch": nm, "points": len(seg),
                    "ca_min": f"{min(cas):.6f}", "ca_max": f"{max(cas):.6f}", "l_min": f"{min(ls):.4f}",
                    "l_max": f"{max(ls):.4f}", "unstable": cnt["unstable"], "unstable_in_plane": cnt["unstable_in_plane"],
                    "unstable_shape": cnt["unstable_shape"], "l_at_ca0.33": "" if l33 is None else f"{l33:.4f}"})
        pts = list(zip(cas, ls))
        if rows[0].get("unstable_shape", "") != "":
            # dashed where a shape eigenvalue is unstable
            cur, cur_u = [], None
            for r in seg:
                u = r["unstable_shape"] not in ("", "0")
                if cur_u is not None and u != cur_u:
                    series.append({"pts": cur + [(f(r["param"]), f(r["l"]))], "dashed": cur_u, "color": color})
                    cur = []
                cur.append((f(r["param"]), f(r["l"])))
                cur_u = u
            series.append({"pts": cur, "dashed": cur_u, "color": color})
        else:
            series.append({"pts": pts, "dashed": dash_middle and k == 1 and len(segs) == 3, "color": color})
    # label the first piece of this run
    for sr in series:
        if sr["color"] == color:
            sr["label"] = label
            break
    return man


def main():
    out = []
    series = []
    man = branch_table("c2e-5", "c = 2e-5, 20 rings (dashed: between the folds)", out, series, "#1f77b4", True)
    if os.path.exists(os.path.join(RES, "c2e-5_r10", "branch.csv")):
        branch_table("c2e-5_r10", "c = 2e-5, 10 rings (dashed: an unstable shape eigenvalue)", out, series,
                     "#9467bd", False)
    if os.path.exists(os.path.join(RES, "c1e-4", "branch.csv")):
        rows4, _ = load("c1e-4")
        cas = [f(r["param"]) for r in rows4]
        mono = all(b > a for a, b in zip(cas, cas[1:]))
        print(f"c = 1e-4: Ca increases at every point: {mono}")
        branch_table("c1e-4", "c = 1e-4, 20 rings", out, series, "#2ca02c", False)
    markers = [(0.33, 4.158, "#d62728", "time-stepped, validation/bistability (RK4)"), (0.33, 14.334, "#d62728", "")]
    for fo in man["folds"]:
        markers.append((fo["param"], fo["l"], "black", ""))
    if man["folds"]:
        markers[-1] = markers[-1][:3] + ("folds, 20 rings (lamina continue)",)
    svg(series, markers, os.path.join(RES, "s-curve.svg"),
        "Yeoh disc, planar extension, K_B = 1e-3: steady states (lamina continue; 2-core VM, 1 thread)")
    with open(os.path.join(RES, "summary.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(out[0].keys()))
        w.writeheader()
        w.writerows(out)
    for r in out:
        print(r)
    for fo in man["folds"]:
        print(f"fold Ca = {fo['param']:.7f}, l = {fo['l']:.4f}")
    for st in ("steady_ca0.33_rest", "steady_ca0.33_stretched", "steady_ca0.40_rest", "eigs_ca0.33_compact", "eigs_ca0.33_stretched"):
        d = os.path.join(RES, st)
        if not os.path.exists(os.path.join(d, "manifest.json")):
            continue
        m = json.load(open(os.path.join(d, "manifest.json")))
        e = m.get("eigenvalues") or {}
        vals = e.get("values", []) if isinstance(e, dict) else []
        print(f"{st}: outcome {m.get('outcome')}, l = {m['last']['l']:.6f}, residual {m['residual']:.1e}, "
              f"eigenvalues {[(round(v['re'], 6), round(v['out_of_plane'], 3), round(v.get('material_rotation', 0), 3)) for v in vals]}")


if __name__ == "__main__":
    main()
