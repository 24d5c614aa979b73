"""Compare the re-checked eigenvalues (results/) with the published ones (../newton, ../yeoh-s-curve).

    python3 validation/eig-recheck/postprocess.py
Prints a markdown table per part; numbers only, no plots.
"""
import csv
import os

HERE = os.path.dirname(os.path.abspath(__file__))
V = os.path.join(HERE, "..")


def eigs(path):
    with open(path) as f:
        return [(float(r["re"]), float(r["im"]), float(r["out_of_plane"]), float(r["material_rotation"])) for r in csv.DictReader(f)]


def fmt(es):
    return "; ".join(f"{re:+.6f}" + (f" ± {abs(im):.6f}i" if im else "") for re, im, _, _ in es)


def unstable_shape(es):
    return sum(1 for re, _, _, rot in es if re > 0 and rot < 0.5)


print("| state | published (3 eigenvalues, old selection) | re-checked (4, fixed selection) | unstable shape modes, old / new |")
print("|---|---|---|---|")
for ca in ["0.30", "0.32", "0.33", "0.335"]:
    new = eigs(os.path.join(HERE, "results", f"nh_ca{ca}", "eigenvalues.csv"))
    print(f"| neo-Hookean disc, Ca = {ca} | (table in ../newton) | {fmt(new)} | – / {unstable_shape(new)} |")
for name, old in [("compact", "eigs_ca0.33_compact"), ("stretched", "eigs_ca0.33_stretched")]:
    o = eigs(os.path.join(V, "yeoh-s-curve", "results", old, "eigenvalues.csv"))
    n = eigs(os.path.join(HERE, "results", f"yeoh_{name}", "eigenvalues.csv"))
    print(f"| Yeoh c = 2e-5, Ca = 0.33, {name} | {fmt(o)} | {fmt(n)} | {unstable_shape(o)} / {unstable_shape(n)} |")

old_b = os.path.join(V, "yeoh-s-curve", "results", "c2e-5_r10", "branch.csv")
new_b = os.path.join(HERE, "results", "c2e-5_r10", "branch.csv")
if os.path.exists(new_b):
    rows = lambda p: list(csv.DictReader(open(p)))
    o, n = rows(old_b), rows(new_b)
    print()
    print(f"10-ring branch: {len(o)} points published, {len(n)} re-checked")
    print("| Ca | l | unstable (published) | unstable (re-checked) | unstable_shape (pub / new) | eig0 (pub / new) |")
    print("|---|---|---|---|---|---|")
    diff = 0
    for a, b in zip(o, n):
        if a["unstable"] != b["unstable"] or a.get("unstable_shape") != b.get("unstable_shape"):
            diff += 1
        print(f"| {float(b['param']):.6f} | {float(b['l']):.4f} | {a['unstable']} | {b['unstable']} | {a.get('unstable_shape')} / {b.get('unstable_shape')} | {float(a['eig0_re']):+.5f} / {float(b['eig0_re']):+.5f} |")
    print(f"\npoints whose unstable counts differ: {diff}")
