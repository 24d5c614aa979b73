"""The table of validation/branch-stability-cost from its results folder."""
import json, pathlib, sys

r = pathlib.Path(sys.argv[1])
print("| mesh | --eigs | points | folds | mobility applications | wall (manifest) | eigenvalue solves with a certain count | ratio apps | ratio wall |")
print("|---|---|---|---|---|---|---|---|---|")
for rings in (10, 20):
    base = None
    for e in (0, 3):
        m = r / f"r{rings}_eigs{e}.manifest.json"
        if not m.exists():
            continue
        j = json.loads(m.read_text())
        st = j.get("stability")
        certain = f"{st['certain']} of {st['calls']} ({st['dense']} dense LU, {st['solves']} solves)" if st else "-"
        apps, wall = j["mobility_applications"], j["wall_time_s"]
        if e == 0:
            base = (apps, wall)
        ratio = f"{apps / base[0]:.2f} | {wall / base[1]:.2f}" if base and e else "1 | 1"
        print(f"| {rings} rings ({j['n_nodes']} nodes) | {e} | {j['points']} | {len(j['folds'])} | {apps} | {wall:.1f} s | {certain} | {ratio} |")
