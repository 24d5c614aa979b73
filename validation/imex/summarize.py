"""Summarize validation/imex/results: steps, final step size, wall time, implicit work, and the
largest difference of l, lz and the elastic energy between imex and bs32 at the common rows."""
import csv, json, os, sys

root = sys.argv[1]
rows = {}
for d in sorted(os.listdir(root)):
    p = os.path.join(root, d, "manifest.json")
    if not os.path.exists(p):
        continue
    m = json.load(open(p))
    method, rings = d.rsplit("-", 1)
    obs = list(csv.DictReader(open(os.path.join(root, d, "observables.csv"))))
    rows[(method, int(rings))] = (m, obs)

print("method,rings,nodes,outcome,steps,rejected,h_final,wall_s,threads,rhs_evals,gmres_iterations,factorizations,l_final,max_rel_diff_l_vs_bs32,max_abs_diff_lz_vs_bs32,max_rel_diff_energy_vs_bs32")
for (method, rings), (m, obs) in sorted(rows.items(), key=lambda k: (k[0][1], k[0][0])):
    imp = m.get("implicit") or {}
    diffs = ["", "", ""]
    ref = rows.get(("bs32", rings))
    if method != "bs32" and ref is not None:
        rt = {round(float(r["t"]), 9): r for r in ref[1]}
        dl = dz = de = 0.0
        for r in obs:
            q = rt.get(round(float(r["t"]), 9))
            if q is None:
                continue
            dl = max(dl, abs(float(r["l"]) - float(q["l"])) / float(q["l"]))
            dz = max(dz, abs(float(r["lz"]) - float(q["lz"])))
            de = max(de, abs(float(r["e_elastic"]) - float(q["e_elastic"])) / max(float(q["e_elastic"]), 1e-300))
        diffs = [f"{dl:.2e}", f"{dz:.2e}", f"{de:.2e}"]
    last = m["last"]
    print(",".join(str(v) for v in [method, rings, m["n_nodes"], m["outcome"], m["steps"], m["rejected_steps"],
          f"{last['h']:.4e}", f"{m['wall_time_s']:.2f}", m["threads"], imp.get("rhs_evals", ""),
          imp.get("gmres_iterations", ""), imp.get("factorizations", ""), f"{last['l']:.7f}"] + diffs))
