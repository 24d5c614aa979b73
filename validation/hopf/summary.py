"""Summary of validation/hopf: per case, the points, their complex pairs and the Hopf points."""
import csv, json, pathlib, sys

r = pathlib.Path(sys.argv[1])
for case in sorted(p for p in r.iterdir() if p.is_dir()):
    m, b = case / "manifest.json", case / "branch.csv"
    if not (m.exists() and b.exists()):
        print(f"## {case.name}: no output\n")
        continue
    j = json.loads(m.read_text())
    rows = list(csv.DictReader(open(b)))
    k = 0
    while f"eig{k}_re" in rows[0]:
        k += 1
    print(f"## {case.name}: {j['n_nodes']} nodes, {len(rows)} points, {len(j['folds'])} fold(s), "
          f"{len(j['branch_points'])} branch point(s)/candidate(s), status {j['status']}")
    st = j.get("stability", {})
    print(f"eigenvalue solves: {st.get('calls')} ({st.get('certain')} certain); "
          f"mobility applications {j['mobility_applications']}; wall {j['wall_time_s']:.1f} s\n")
    print("| ca | l | unstable | rightmost complex pair (re, im) | eigenvalues listed (re+im i) |")
    print("|---|---|---|---|---|")
    for x in rows:
        eigs = [(float(x[f'eig{q}_re']), float(x[f'eig{q}_im'])) for q in range(k) if x[f'eig{q}_re'] != ""]
        cp = [e for e in eigs if e[1] > 1e-6]
        best = max(cp, key=lambda e: e[0]) if cp else None
        bs = f"{best[0]:.5f}, {best[1]:.5f}" if best else "none"
        ls = " ".join(f"{e[0]:.4f}{e[1]:+.4f}i" for e in eigs)
        print(f"| {float(x['param']):.5f} | {float(x['l']):.4f} | {x['unstable']} | {bs} | {ls} |")
    hp = j.get("hopf_points", [])
    print(f"\nHopf points: {len(hp)}")
    for h in hp:
        print(f"- {'located' if h['located'] else 'not located'} at ca = {h['param']:.8f}, l = {h['l']:.5f}, "
              f"omega = {h['omega']:.6f}, pair {h['eigenvalue'][0]:.2e} +- {h['eigenvalue'][1]:.6f}i "
              f"(bracket {h['bracket'][0]:.6f} .. {h['bracket'][1]:.6f}: {h['lambda_a']} -> {h['lambda_b']}), "
              f"direction {h['direction']:+d}")
    print()
