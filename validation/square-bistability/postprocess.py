"""Paper Fig. 9 (fig:resp_sqr_csh), Yeoh square in planar extension: Ca_c (fold of the compact
branch, the smaller l) and Ca_s (fold of the stretched branch, the larger l) per c, from the
manifests of `lamina continue` in results/c*/, with the neo-Hookean Ca_c (c = 0) from
../critical-ca-shapes/results/square_planar. python3 + numpy only. Writes results/phase.csv,
results/phase.md, results/branches.svg (l against Ca for every c, folds marked) and
results/phase.svg (Ca_c, Ca_s against c)."""
import csv
import glob
import json
import os
import re

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
R = os.path.join(HERE, "results")
NH = os.path.join(HERE, "..", "critical-ca-shapes", "results", "square_planar")
COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]


def wall(d):
    for p in glob.glob(os.path.join(d, "*.log")):
        m = re.search(r"wall_s=([0-9.]+)", open(p).read())
        if m:
            return float(m.group(1))
    return float("nan")


def branch(d):
    with open(os.path.join(d, "branch.csv")) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def folds_of(d):
    m = json.load(open(os.path.join(d, "manifest.json")))
    return m, sorted(m.get("folds", []), key=lambda f: f["l"])


def svg_plot(path, series, xlabel, ylabel, title, marks=(), xlim=None, ylim=None, logx=False):
    """series: (label, x, y, color, dashed); marks: (x, y, color, text). A plain SVG line plot."""
    W, H, L, Rm, T, B = 640, 440, 70, 170, 40, 55
    xs = np.concatenate([np.asarray(s[1], float) for s in series] + [np.array([m[0] for m in marks], float)])
    ys = np.concatenate([np.asarray(s[2], float) for s in series] + [np.array([m[1] for m in marks], float)])
    tx = (lambda v: np.log10(v)) if logx else (lambda v: np.asarray(v, float))
    x0, x1 = xlim if xlim else (np.nanmin(tx(xs)), np.nanmax(tx(xs)))
    if xlim and logx:
        x0, x1 = np.log10(xlim[0]), np.log10(xlim[1])
    y0, y1 = ylim if ylim else (np.nanmin(ys), np.nanmax(ys))
    dx, dy = (x1 - x0) or 1.0, (y1 - y0) or 1.0
    if not xlim:
        x0, x1 = x0 - 0.03 * dx, x1 + 0.03 * dx
    if not ylim:
        y0, y1 = y0 - 0.05 * dy, y1 + 0.05 * dy

    def px(v):
        return L + (tx(v) - x0) / (x1 - x0) * (W - L - Rm)

    def py(v):
        return H - B - (np.asarray(v, float) - y0) / (y1 - y0) * (H - T - B)

    out = ['<svg xmlns="http://www.w3.org/2000/svg" width="%d" height="%d" font-family="sans-serif" font-size="11">' % (W, H),
           '<rect width="100%" height="100%" fill="white"/>',
           '<rect x="%d" y="%d" width="%d" height="%d" fill="none" stroke="black"/>' % (L, T, W - L - Rm, H - T - B),
           '<text x="%d" y="22" font-size="12">%s</text>' % (L, title)]
    for v in np.linspace(x0, x1, 6):
        xv = 10 ** v if logx else v
        out.append('<text x="%.1f" y="%d" text-anchor="middle">%s</text>' % (px(xv), H - B + 15, "%.3g" % xv))
    for v in np.linspace(y0, y1, 6):
        out.append('<text x="%d" y="%.1f" text-anchor="end">%s</text>' % (L - 4, py(v) + 4, "%.3g" % v))
    out.append('<text x="%d" y="%d" text-anchor="middle">%s</text>' % ((L + W - Rm) / 2, H - 12, xlabel))
    out.append('<text x="16" y="%d" transform="rotate(-90 16 %d)" text-anchor="middle">%s</text>' % ((T + H - B) / 2, (T + H - B) / 2, ylabel))
    for i, (lab, x, y, col, dashed) in enumerate(series):
        x, y = np.asarray(x, float), np.asarray(y, float)
        ok = np.isfinite(x) & np.isfinite(y)
        pts = " ".join("%.1f,%.1f" % (px(a), py(b)) for a, b in zip(x[ok], y[ok]))
        out.append('<polyline fill="none" stroke="%s" stroke-width="1.5"%s points="%s"/>' % (col, ' stroke-dasharray="5,3"' if dashed else "", pts))
        for a, b in zip(x[ok], y[ok]):
            out.append('<circle cx="%.1f" cy="%.1f" r="2" fill="%s"/>' % (px(a), py(b), col))
        out.append('<line x1="%d" y1="%d" x2="%d" y2="%d" stroke="%s" stroke-width="2"%s/>' % (W - Rm + 10, T + 14 + 16 * i, W - Rm + 30, T + 14 + 16 * i, col, ' stroke-dasharray="5,3"' if dashed else ""))
        out.append('<text x="%d" y="%d">%s</text>' % (W - Rm + 35, T + 18 + 16 * i, lab))
    for (a, b, col, text) in marks:
        out.append('<rect x="%.1f" y="%.1f" width="7" height="7" fill="none" stroke="%s" stroke-width="1.5"/>' % (px(a) - 3.5, py(b) - 3.5, col))
        if text:
            out.append('<text x="%.1f" y="%.1f" font-size="9" fill="%s">%s</text>' % (px(a) + 6, py(b) - 4, col, text))
    out.append("</svg>")
    open(path, "w").write("\n".join(out) + "\n")


if __name__ == "__main__":
    rows = []
    for d in sorted(glob.glob(os.path.join(R, "c*"))):
        if not os.path.exists(os.path.join(d, "manifest.json")):
            continue
        m, folds = folds_of(d)
        b = branch(d)
        r = dict(c=m["scene"]["c"], ca_c="", l_c="", ca_s="", l_s="", width="", points=len(b["param"]),
                 ca_last=b["param"][-1], l_last=b["l"][-1], lz_max=float(np.nanmax(np.abs(b["lz"]))),
                 wall_s=wall(d), source=os.path.relpath(d, HERE), message=m.get("message", ""), status=m.get("status", ""))
        if len(folds) >= 1:
            r["ca_c"], r["l_c"] = folds[0]["param"], folds[0]["l"]
        if len(folds) >= 2:
            r["ca_s"], r["l_s"] = folds[1]["param"], folds[1]["l"]
            r["width"] = r["ca_c"] - r["ca_s"]
        if len(folds) > 2:
            r["message"] += "; %d folds" % len(folds)
        # the steepest secant between consecutive computed points (negative where it folds back)
        sl = np.diff(b["param"]) / np.diff(b["l"])
        k = int(np.argmin(sl))
        r["min_dca_dl"], r["ca_steep"] = float(sl[k]), float(b["param"][k:k + 2].mean())
        rows.append(r)
    rows.sort(key=lambda r: r["c"])
    nh = None
    if os.path.exists(os.path.join(NH, "manifest.json")):
        nh = folds_of(NH)[1][0]

    keys = list(rows[0].keys())
    with open(os.path.join(R, "phase.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        if nh:
            w.writerow(dict(c=0.0, ca_c=nh["param"], l_c=nh["l"], source="../critical-ca-shapes/results/square_planar", message="neo-Hookean"))
        w.writerows(rows)

    def fmt(v, p="%.7f"):
        return p % v if v != "" else "—"

    with open(os.path.join(R, "phase.md"), "w") as f:
        f.write("| c | Ca_c (l) | Ca_s (l) | Ca_c - Ca_s | steepest secant dCa/dl (at Ca) | points | last point (Ca, l) | max abs lz | wall s | end |\n|---|---|---|---|---|---|---|---|---|---|\n")
        if nh:
            f.write("| 0 | %.7f (%.3f) | — | — | | | | | | ../critical-ca-shapes/results/square_planar |\n" % (nh["param"], nh["l"]))
        for r in rows:
            f.write("| %g | %s (%s) | %s (%s) | %s | %.2e (%.4f) | %d | %.4f, %.3f | %.1e | %.0f | %s |\n" % (
                r["c"], fmt(r["ca_c"]), fmt(r["l_c"], "%.3f"), fmt(r["ca_s"]), fmt(r["l_s"], "%.3f"),
                fmt(r["width"], "%.5f"), r["min_dca_dl"], r["ca_steep"], r["points"], r["ca_last"], r["l_last"], r["lz_max"], r["wall_s"], r["message"]))
    print(open(os.path.join(R, "phase.md")).read())

    series, marks = [], []
    for i, r in enumerate(rows):
        b = branch(os.path.join(HERE, r["source"]))
        col = COLORS[i % len(COLORS)]
        series.append(("c = %g" % r["c"], b["param"], b["l"], col, False))
        for k in ("c", "s"):
            if r["ca_" + k] != "":
                marks.append((r["ca_" + k], r["l_" + k], col, "Ca_%s" % k))
    svg_plot(os.path.join(R, "branches.svg"), series, "Ca", "steady l (= l_x, diagonal on x)",
             "Yeoh square, planar extension, 32 cells (lamina continue); squares: folds", marks)

    bi = [r for r in rows if r["ca_s"] != ""]
    if bi:
        ser = [("Ca_c", ([0.0] if nh else []) + [r["c"] for r in bi], ([nh["param"]] if nh else []) + [r["ca_c"] for r in bi], COLORS[0], False),
               ("Ca_s", [r["c"] for r in bi], [r["ca_s"] for r in bi], COLORS[1], False)]
        mk = [(r["c"], r["ca_steep"], "black", "no fold (steepest rise)") for r in rows if r["ca_s"] == "" and r["ca_c"] == ""]
        svg_plot(os.path.join(R, "phase.svg"), ser, "c (Yeoh)", "Ca", "Yeoh square, planar: bistable between Ca_s and Ca_c (lamina)", mk)

    # where the bistability ends: the window's zero, extrapolated from the two largest bistable c,
    # linearly and with the cusp scaling width ~ (c* - c)^(3/2)
    if len(bi) >= 2:
        (c1, w1), (c2, w2) = [(r["c"], r["width"]) for r in bi[-2:]]
        lin = c2 + w2 * (c2 - c1) / (w1 - w2)
        a1, a2 = w1 ** (2 / 3), w2 ** (2 / 3)
        cusp = c2 + a2 * (c2 - c1) / (a1 - a2)
        msg = ("bistability end, extrapolated from c = %g (width %.5f) and %g (width %.5f): "
               "c* = %.3g (linear), %.3g (cusp scaling width^(2/3) linear)" % (c1, w1, c2, w2, lin, cusp))
        print(msg)
        with open(os.path.join(R, "phase.md"), "a") as f:
            f.write("\n" + msg + "\n")
