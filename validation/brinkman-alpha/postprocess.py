"""Paper Fig. 14 (fig:res_alpha): Yeoh square, c = 1e-4, steady branches l(Ca) with the
Brinkmanlet at several alpha, planar and biaxial. Folds from the manifests of `lamina continue`
in results/*/ (alpha = 0, planar: ../square-bistability/results/c1e-4). python3 + numpy only
(the SVG writer is ../square-bistability/postprocess.py's). Writes results/alpha.csv,
results/alpha.md, results/branches_planar.svg, results/branches_biaxial.svg."""
import csv
import glob
import importlib.util
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
R = os.path.join(HERE, "results")
spec = importlib.util.spec_from_file_location("sqb", os.path.join(HERE, "..", "square-bistability", "postprocess.py"))
sqb = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sqb)

dirs = sorted(glob.glob(os.path.join(R, "*_planar")) + glob.glob(os.path.join(R, "*_biaxial")) + glob.glob(os.path.join(R, "*_fine")) + glob.glob(os.path.join(R, "*_check")))
dirs.append(os.path.join(HERE, "..", "square-bistability", "results", "c1e-4"))
rows = []
for d in dirs:
    if not os.path.exists(os.path.join(d, "manifest.json")):
        continue
    m, folds = sqb.folds_of(d)
    b = sqb.branch(d)
    sc = m["scene"]
    alpha = sc["hydro"]["alpha"] if sc["hydro"]["kernel"] == "brinkman" else 0.0
    r = dict(case=os.path.basename(os.path.normpath(d)), flow=sc["flow"]["kind"], alpha=alpha, kernel=sc["hydro"]["kernel"], ca_c="", l_c="", ca_s="", l_s="", width="",
             points=len(b["param"]), ca_first=b["param"][0], l_first=b["l"][0], ca_last=b["param"][-1], l_last=b["l"][-1],
             lz_max=float(np.nanmax(np.abs(b["lz"]))), wall_s=sqb.wall(d), source=os.path.relpath(d, HERE),
             message=m.get("message", ""), status=m.get("status", ""))
    if len(folds) >= 1:
        r["ca_c"], r["l_c"] = folds[0]["param"], folds[0]["l"]
    if len(folds) >= 2:
        r["ca_s"], r["l_s"] = folds[1]["param"], folds[1]["l"]
        r["width"] = r["ca_c"] - r["ca_s"]
    if len(folds) > 2:
        r["message"] += "; %d folds" % len(folds)
    # monotone in Ca along the whole branch (no fold): dCa > 0 at every step
    r["monotone"] = bool(np.all(np.diff(b["param"]) > 0))
    # the steepest secant of the sampled branch: smallest dCa/dl between consecutive points
    # (negative on a branch with folds), and the Ca, l at its middle: where the transition is
    sl = np.diff(b["param"]) / np.diff(b["l"])
    k = int(np.argmin(sl))
    r["min_dca_dl"], r["ca_steep"], r["l_steep"] = float(sl[k]), float(b["param"][k:k + 2].mean()), float(b["l"][k:k + 2].mean())
    rows.append(r)
rows.sort(key=lambda r: (r["flow"], r["alpha"], r["case"]))

with open(os.path.join(R, "alpha.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
    w.writeheader()
    w.writerows(rows)


def fmt(v, p="%.6f"):
    return p % v if v != "" else "—"


with open(os.path.join(R, "alpha.md"), "w") as f:
    f.write("| case | flow | alpha | Ca_c (l) | Ca_s (l) | window Ca_c - Ca_s | Ca monotone | steepest secant dCa/dl (at Ca, l) | points | first (Ca, l) | last (Ca, l) | max abs lz | wall s | end |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        f.write("| %s | %s | %s | %s (%s) | %s (%s) | %s | %s | %.2e (%.4f, %.2f) | %d | %.4f, %.3f | %.4f, %.3f | %.1e | %.0f | %s |\n" % (
            r["case"], r["flow"], "0 (regularized)" if r["alpha"] == 0 else "%g" % r["alpha"], fmt(r["ca_c"]), fmt(r["l_c"], "%.3f"),
            fmt(r["ca_s"]), fmt(r["l_s"], "%.3f"), fmt(r["width"], "%.4g"), "yes" if r["monotone"] else "no", r["min_dca_dl"], r["ca_steep"], r["l_steep"], r["points"],
            r["ca_first"], r["l_first"], r["ca_last"], r["l_last"], r["lz_max"], r["wall_s"], r["message"]))
print(open(os.path.join(R, "alpha.md")).read())

for flow in ("planar", "biaxial"):
    sel = [r for r in rows if r["flow"] == flow]
    if not sel:
        continue
    series, marks = [], []
    for i, r in enumerate(sel):
        b = sqb.branch(os.path.join(HERE, r["source"]))
        col = sqb.COLORS[i % len(sqb.COLORS)]
        series.append(("alpha = %s%s" % ("0 (reg.)" if r["alpha"] == 0 else "%g" % r["alpha"], " fine" if r["case"].endswith("fine") else " check" if r["case"].endswith("check") else ""), b["param"], b["l"], col, False))
        for k in ("c", "s"):
            if r["ca_" + k] != "":
                marks.append((r["ca_" + k], r["l_" + k], col, ""))
    sqb.svg_plot(os.path.join(R, "branches_%s.svg" % flow), series, "Ca", "steady l (= l_x)",
                 "Yeoh square c = 1e-4, %s, Brinkman alpha scan (lamina); squares: folds" % flow, marks)
