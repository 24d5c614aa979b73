"""Tables of validation/precond: GMRES iterations per Newton step of each run folder copy."""
import csv, glob, os, sys

R = sys.argv[1]
rows = []
times = {}
base20 = []
with open(os.path.join(R, "timings.csv")) as f:
    for t in csv.DictReader(f):
        if t["case"] == "base20":
            base20.append(t)
        else:
            times[(t["case"], t["precond"], t["rings"], t["from"])] = t
print("| run | rings | kappa h | from | Newton steps | GMRES per step | total | per step | final residual | l | wall s | user s | max RSS MB | load |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
def key(d):
    b = os.path.basename(d)
    parts = b.split("-")
    return (parts[0], parts[1], int(parts[2]) if parts[2].isdigit() else 0, b)
for d in sorted(glob.glob(os.path.join(R, "*-*-*")), key=key):
    if not os.path.isdir(d):
        continue
    b = os.path.basename(d)
    chain, pc, n = b.split("-")[:3]
    if chain == "base20":
        n = "20"
        chain = "rule"
        rep = b
    with open(os.path.join(d, "newton.csv")) as f:
        h = list(csv.DictReader(f))
    steps = h[1:]
    g = [int(s["gmres_iters"]) for s in steps]
    n = int(n)
    kh = 43.684 / n if chain == "kfix" else 2.1842
    import json
    m = json.load(open(os.path.join(d, "manifest.json")))
    frm = "rest"
    for t in times.values():
        if t["case"] == chain and t["precond"] == pc and int(t["rings"]) == n:
            frm = t["from"]
            tt = t
    tt = [t for t in times.values() if t["case"] == chain and t["precond"] == pc and int(t["rings"]) == n]
    tt = tt[-1] if tt else None
    if b.startswith("base20"):
        reps = [t for t in base20 if t["precond"] == pc]
        k = int(b.rsplit("rep", 1)[1]) - 1
        tt = reps[k] if k < len(reps) else None
        frm = "rest"
    w = f"{float(tt['wall_s']):.1f}" if tt else ""
    u = f"{float(tt['user_s']):.1f}" if tt else ""
    rss = f"{int(tt['max_rss_kb'])/1024:.0f}" if tt else ""
    ld = tt["load_1min_at_start"] if tt else ""
    print(f"| {b} | {n} | {kh:.2f} | {frm} | {len(steps)} | {' '.join(map(str, g))} | {sum(g)} | {sum(g)/max(1,len(g)):.1f} | {float(h[-1]['residual']):.1e} | {float(h[-1]['l']):.8f} | {w} | {u} | {rss} | {ld} |")
