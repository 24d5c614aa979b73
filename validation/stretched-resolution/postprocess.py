#!/usr/bin/env python3
"""Both folds of the Yeoh c = 2e-5 disc (Ca_c: the compact branch turns; Ca_s: the stretched
branch turns) against the mesh: results/r<N>/ of run.sh -> results/summary.csv (one row per mesh),
results/differences.csv (each mesh against the paper mesh and against the previous mesh), the
observed order from three meshes where they allow one, and the README table on stdout.

When the full run folders are still there ($WORK, default runs/stretched-resolution), it also
measures the stretched meshes from the frames (one per branch point, fold points included):
results/r<N>/edges.csv with the longest edge h_max and kappa * h_max at every point.
Python standard library only."""
import csv
import json
import math
import os
import re
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from orders import observed_order  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
RES = os.path.join(HERE, "results")
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
WORK = os.environ.get("WORK", os.path.join(ROOT, "runs", "stretched-resolution"))


def floats(text):
    return [float(x) for x in text.split()]


def vtp_arrays(path):
    t = open(path).read()
    pts = floats(re.search(r'Name="points"[^>]*>(.*?)</DataArray>', t, re.S).group(1))
    conn = [int(x) for x in re.search(r'Name="connectivity"[^>]*>(.*?)</DataArray>', t, re.S).group(1).split()]
    s1 = floats(re.search(r'Name="stretch1"[^>]*>(.*?)</DataArray>', t, re.S).group(1))
    return pts, conn, s1


def edges_csv(name, man):
    """kappa * (longest edge) at every branch point, from the frames (frame k = branch.csv row k)."""
    fr = os.path.join(WORK, name, "frames")
    out = os.path.join(RES, name, "edges.csv")
    if not os.path.isdir(fr):
        return
    rows = list(csv.DictReader(open(os.path.join(RES, name, "branch.csv"))))
    files = sorted(f for f in os.listdir(fr) if f.endswith(".vtp"))
    if len(files) != len(rows):
        print(f"{name}: {len(files)} frames for {len(rows)} branch rows: edges.csv not written")
        return
    kappa = man["scene"]["hydro"]["kappa"]
    table = []
    for r, f in zip(rows, files):
        pts, conn, s1 = vtp_arrays(os.path.join(fr, f))
        xs = pts[0::3]
        lx = max(xs) - min(xs)
        if abs(lx - float(r["l"])) > 1e-6 * lx:
            print(f"{name}: frame {f} has l = {lx}, branch row {r['l']}: edges.csv not written")
            return
        hmax = hxmax = 0.0
        for k in range(0, len(conn), 3):
            tri = conn[k:k + 3]
            for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
                d = [pts[3 * a + i] - pts[3 * b + i] for i in range(3)]
                h = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
                hmax = max(hmax, h)
                hxmax = max(hxmax, abs(d[0]))
        table.append({"param": r["param"], "l": r["l"], "fold": r["fold"], "h_max": f"{hmax:.6f}",
                      "hx_max": f"{hxmax:.6f}", "kappa_h_max": f"{kappa * hmax:.4f}",
                      "stretch1_max": f"{max(s1):.4f}"})
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)


def run_info(name):
    d = os.path.join(RES, name)
    man = json.load(open(os.path.join(d, "manifest.json")))
    mesh = json.load(open(os.path.join(d, f"{name}.mesh.txt")))
    txt = open(os.path.join(d, f"{name}.txt")).read()
    wall = re.search(r"wall_s=([0-9.]+)", txt)
    wall = float(wall.group(1)) if wall else None
    up = open(os.path.join(d, f"{name}.uptime")).read().split("\n")
    load = re.search(r"load average: ([0-9.]+), ([0-9.]+), ([0-9.]+)", up[1])
    folds = man["folds"]
    if man["status"] != "finished":
        # a run stopped before its end (see README): its manifest is the one written at the start,
        # the folds are in the progress log
        log = open(os.path.join(d, f"{name}.log")).read()
        folds = [{"param": float(a), "l": float(b), "mobility_applications": int(c)} for a, b, c in
                 re.findall(r"fold at ca = ([0-9.]+), l = ([0-9.]+) \((\d+) mobility applications\)", log)]
        man = dict(man, points=log.count("  ca = "), mobility_applications="",
                   message=f"stopped (partial): {man['status']}")
        stop = os.path.join(d, f"{name}.stopped")
        if not wall and os.path.exists(stop):
            t0 = open(os.path.join(d, f"{name}.uptime")).read().split()[0]
            t1 = open(stop).read().split()[0]
            hms = lambda t: int(t[11:13]) * 3600 + int(t[14:16]) * 60 + int(t[17:19])  # noqa: E731
            wall = float((hms(t1) - hms(t0)) % 86400)
    folds = sorted(folds, key=lambda x: x["l"])  # compact fold: smaller l
    return man, mesh, (wall if wall is not None else man["wall_time_s"]), up[0], load.group(1), folds


def order(h, f):
    """Observed order p from three meshes (spacings h, values f); None when the differences
    change sign."""
    return observed_order(h, f, 1e-6, 12.0)


SERIES = {"": "kappa l_min = 2.1842 (default)", "_k20": "kappa = 43.684 fixed (the paper mesh's)"}


def main():
    names = sorted((x for x in os.listdir(RES)
                    if re.fullmatch(r"r\d+(_k20)?", x) and os.path.exists(os.path.join(RES, x, "manifest.json"))),
                   key=lambda x: (x.endswith("_k20"), int(re.match(r"r(\d+)", x).group(1))))
    summ = []
    for name in names:
        n = int(re.match(r"r(\d+)", name).group(1))
        suffix = name[len(f"r{n}"):]
        man, mesh, wall, start, load1, folds = run_info(name)
        edges_csv(name, man)
        kh_s = ""
        ep = os.path.join(RES, name, "edges.csv")
        if os.path.exists(ep) and len(folds) == 2:
            er = [r for r in csv.DictReader(open(ep)) if r["fold"] == "1"]
            er.sort(key=lambda r: float(r["l"]))
            if len(er) == 2:
                kh_s = er[1]["kappa_h_max"]
        row = {"run": name, "series": SERIES[suffix], "rings": n, "nodes": man["n_nodes"], "elements": mesh["n_tris"],
               "l_min_rest": f"{mesh['l_min']:.6f}", "kappa": f"{man['scene']['hydro']['kappa']:.4f}",
               "kappa_l_min": f"{man['scene']['hydro']['kappa'] * mesh['l_min']:.4f}",
               "status": man["status"], "points": man["points"]}
        for k, nm in enumerate(("c", "s")):
            fo = folds[k] if k < len(folds) else None
            row[f"ca_{nm}"] = f"{fo['param']:.8f}" if fo else ""
            row[f"l_{nm}"] = f"{fo['l']:.5f}" if fo else ""
            row[f"mob_{nm}"] = fo.get("mobility_applications", "") if fo else ""
        row.update({"kappa_h_max_at_s": kh_s, "mobility_applications": man.get("mobility_applications", ""),
                    "wall_s": f"{wall:.1f}", "start_utc": start, "load1_at_start": load1, "message": man["message"]})
        summ.append(row)
    with open(os.path.join(RES, "summary.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(summ[0]))
        w.writeheader()
        w.writerows(summ)

    print("| rings | kappa (kappa l_min) | nodes | elements | Ca_c | l_c | Ca_s | l_s | kappa h_max at Ca_s | mobility applications (fold c / fold s / run) | points | wall (1 thread) | load at start |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in summ:
        print(f"| {r['rings']} | {r['kappa']} ({r['kappa_l_min']}) | {r['nodes']} | {r['elements']} | {r['ca_c']} | {r['l_c']} | {r['ca_s']} | {r['l_s']} | "
              f"{r['kappa_h_max_at_s']} | {r['mob_c']} / {r['mob_s']} / {r['mobility_applications']} | {r['points']} | {r['wall_s']} s | {r['load1_at_start']} |")

    keys = ("ca_c", "l_c", "ca_s", "l_s")
    done = {r["run"]: r for r in summ if r["ca_c"] and r["ca_s"]}
    diffs = []
    orders = []
    for suffix in SERIES:
        # the 20-ring run is the paper mesh in both series (kappa = 2.1842 / 0.05 = 43.684)
        by = {int(re.match(r"r(\d+)", k).group(1)): v for k, v in done.items()
              if k.endswith(suffix) and (suffix or not k.endswith("_k20"))}
        if suffix and "r20" in done:
            by[20] = done["r20"]
        prev = None
        for n in sorted(by):
            r = by[n]
            for ref in ((20,) if n != 20 else ()) + ((prev,) if prev is not None and 20 not in (n, prev) else ()):
                if ref not in by or (suffix and n == 20):
                    continue
                diffs.append({"series": SERIES[suffix], "rings": n, "against": ref,
                              "elements_ratio": f"{r['elements'] / by[ref]['elements']:.4f}",
                              **{f"d_{k}": f"{float(r[k]) - float(by[ref][k]):+.6f}" for k in keys},
                              **{f"d_{k}_per_ln_rings": f"{(float(r[k]) - float(by[ref][k])) / math.log(n / ref):+.5f}"
                                 for k in ("ca_c", "ca_s")}})
            prev = n
        for tri in ((20, 21, 22), (14, 20, 28), (20, 28, 40)):
            if not all(n in by for n in tri):
                continue
            h = [1.0 / n for n in tri]
            out = []
            for k in keys:
                f = [float(by[n][k]) for n in tri]
                p = order(h, f)
                if p is None:
                    out.append(f"{k}: none (differences change sign or no order in (0, 12))")
                else:
                    ext = f[2] + (f[2] - f[1]) / ((h[1] / h[2]) ** p - 1)
                    out.append(f"{k}: p = {p:.2f} (Richardson {ext:.6f})")
            orders.append(f"{SERIES[suffix]}, {tri} rings (h = 1/rings): " + "; ".join(out))
    if diffs:
        with open(os.path.join(RES, "differences.csv"), "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(diffs[0]))
            w.writeheader()
            w.writerows(diffs)
        print()
        print("| series | mesh | against | elements ratio | dCa_c | dl_c | dCa_s | dl_s | dCa_c / dln(rings) | dCa_s / dln(rings) |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for d in diffs:
            print(f"| {d['series']} | {d['rings']} | {d['against']} | {d['elements_ratio']} | {d['d_ca_c']} | {d['d_l_c']} | {d['d_ca_s']} | {d['d_l_s']} | {d['d_ca_c_per_ln_rings']} | {d['d_ca_s_per_ln_rings']} |")
    with open(os.path.join(RES, "orders.txt"), "w") as fh:
        for o in orders:
            fh.write(o + "\n")
            print("\nobserved order, " + o)


if __name__ == "__main__":
    main()
