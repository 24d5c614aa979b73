#!/usr/bin/env python3
"""The scaling table of validation/eig-scale: one row per finished eigenvalue run
(results/eig-N*/manifest.json and time-v.txt), written to results/scaling.csv. Runs stopped before
the end (no eigenvalues in the manifest) are left out; README.md gives their per-solve lines."""
import csv, glob, json, os, re

here = os.path.dirname(os.path.abspath(__file__))
rows = []
for d in sorted(glob.glob(os.path.join(here, "results", "eig-*"))):
    m = os.path.join(d, "manifest.json")
    if not os.path.exists(m):
        continue
    j = json.load(open(m))
    e = j.get("eigenvalues")
    if not e:
        continue
    tv = open(os.path.join(d, "time-v.txt")).read()
    get = lambda k: float(re.search(re.escape(k) + r": ([0-9.]+)", tv).group(1))
    s = e["stats"]
    vals = e["values"]
    cpu = get("User time (seconds)") + get("System time (seconds)")
    rows.append({
        "case": os.path.basename(d),
        "rings": j["scene"]["sheet"]["resolution"],
        "nodes": j["n_nodes"],
        "backend": j["scene"]["hydro"]["backend"],
        "threads": j["threads"],
        "certainty": e["certainty"]["kind"],
        "unstable": e["unstable"],
        "listed": len(vals),
        "rightmost": f"{vals[0]['re']:.6e}",
        "solves": s["solves"],
        "restarts": s["restarts"],
        "gmres_iterations": s["gmres_iterations"],
        "gmres_per_solve": f"{s['gmres_iterations'] / s['solves']:.1f}",
        "mobility_applications": s["mobility_applications"],
        "eig_wall_s": f"{e['wall_time_s']:.1f}",
        "newton_wall_s": f"{j['newton_wall_time_s']:.1f}",
        "process_cpu_s": f"{cpu:.1f}",
        "process_wall_s": re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", tv).group(1),
        "cpu_per_mobility_application_s": f"{cpu / s['mobility_applications']:.4f}",
        "peak_rss_mb": f"{get('Maximum resident set size (kbytes)') / 1024:.0f}",
    })
with open(os.path.join(here, "results", "scaling.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
for r in rows:
    print(r)

