#!/usr/bin/env python3
"""Fine-mesh demonstration: FMM runs against the direct run (same scene, same interval).

Reads runs/<name>/{manifest.json, observables.csv, checkpoint.json}; writes summary.csv with,
per run: nodes, steps, wall time per step, speed-up over the direct sum, and the largest
difference from the direct run of each observable over all output rows (relative to the
observable's largest magnitude over the direct run), plus the final node positions'
relative L2 difference. Standard library only.
"""
import csv
import json
import math
import os
import sys

here = os.path.dirname(os.path.abspath(__file__))
runs = os.path.join(here, "runs")
names = ["direct"] + sorted(n for n in os.listdir(runs) if n.startswith("fmm_"))
# deflection and e_bending are left out: the tilted disc stays flat over this interval, so both
# are round-off (deflection < 1e-7, bending energy ~1e-27) and their relative differences mean
# nothing
OBS = ["l", "lx", "ly", "lz", "dmax", "area", "e_elastic", "vmax"]


def load(name):
    d = os.path.join(runs, name)
    with open(os.path.join(d, "manifest.json")) as f:
        man = json.load(f)
    with open(os.path.join(d, "observables.csv")) as f:
        rows = list(csv.DictReader(f))
    with open(os.path.join(d, "checkpoint.json")) as f:
        x = json.load(f)["x"]
    return man, rows, x


ref_man, ref_rows, ref_x = load("direct")
out = []
for name in names:
    man, rows, x = load(name)
    assert len(rows) == len(ref_rows), f"{name}: {len(rows)} rows, direct has {len(ref_rows)}"
    assert len(x) == len(ref_x)
    per_step = man["wall_time_s"] / max(man["steps"], 1)
    rec = {
        "run": name,
        "backend": man["scene"]["hydro"]["backend"],
        "tol": man["scene"]["hydro"]["tol"] if name != "direct" else "",
        "nodes": len(x),
        "steps": man["steps"],
        "t_end": rows[-1]["t"],
        "wall_s": f"{man['wall_time_s']:.1f}",
        "wall_per_step_s": f"{per_step:.3f}",
        "speedup_vs_direct": f"{(ref_man['wall_time_s'] / max(ref_man['steps'], 1)) / per_step:.2f}",
    }
    for k in OBS:
        ref = [float(r[k]) for r in ref_rows]
        val = [float(r[k]) for r in rows]
        # relative to the observable's largest magnitude over the direct run
        scale = max(max(abs(v) for v in ref), 1e-300)
        rec[f"d_{k}"] = f"{max(abs(a - b) for a, b in zip(val, ref)) / scale:.2e}"
    num = sum((a[i] - b[i]) ** 2 for a, b in zip(x, ref_x) for i in range(3))
    den = sum(b[i] ** 2 for b in ref_x for i in range(3))
    rec["d_positions_rel_l2"] = f"{math.sqrt(num / den):.2e}"
    out.append(rec)

with open(os.path.join(here, "summary.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(out[0].keys()))
    w.writeheader()
    w.writerows(out)
for r in out:
    print(", ".join(f"{k}={v}" for k, v in r.items()))
sys.exit(0)
