"""The FMM's far-field error in a simulation's observables (validation/far-field/run.sh).

For each rings folder under results/, compares every case against the `direct` run (the
reference) at the common output times: the largest relative difference over the run of l,
lz, e_elastic, dipole_xx, dipole_yy and vmax (not e_bending: it stays at round-off, 1e-13, in
this run; the tilted disc turns as a flat plane). `direct-rtol1e-5` against `direct` is the
time-stepping error of rtol 1e-4 at the same mesh, the scale against which the far-field
differences are read. Writes results/summary.md and prints it.
Usage: python3 validation/far-field/compare.py
"""
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from post import read_observables  # noqa: E402

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
RES = os.path.join(HERE, "results")
QUANTITIES = ["l", "lz", "e_elastic", "dipole_xx", "dipole_yy", "vmax"]
ORDER = ["fmm-1e-6", "fmm-1e-4", "fmm-1e-3", "direct-rtol1e-5"]


def timings():
    out = {}
    path = os.path.join(RES, "timings.csv")
    if os.path.exists(path):
        with open(path) as f:
            next(f)
            for line in f:
                r = line.strip().split(",")
                out[(r[0], r[1])] = (float(r[2]), r[4])
    return out


def steps(folder):
    with open(os.path.join(folder, "manifest.json")) as f:
        return json.load(f).get("steps", "")


def main():
    lines = []
    tim = timings()
    for rings in sorted((d for d in os.listdir(RES) if d.isdigit()), key=int):
        base = os.path.join(RES, rings)
        if not os.path.isdir(os.path.join(base, "direct")):
            continue
        ref = read_observables(os.path.join(base, "direct"))
        nodes = 2 * int(rings) * (int(rings) + 1) + 1
        lines.append(f"### {rings} rings ({nodes} nodes), against `direct`\n")
        lines.append("Largest relative difference over the output times t = 0.25, 0.5, ..., 4 "
                     "(for lz, relative to its largest value in the run):\n")
        lines.append("| case | rows | " + " | ".join(QUANTITIES) + " | l at t = 4 | steps | wall s (load at start) |")
        lines.append("|---" * (len(QUANTITIES) + 5) + "|")
        w, ld = tim.get((rings, "direct"), (float("nan"), ""))
        lines.append(f"| direct | {len(ref['t'])} | " + " | ".join("0" for _ in QUANTITIES)
                     + f" | {ref['l'][-1]:.8f} | {steps(os.path.join(base, 'direct'))} | {w:.0f} ({ld}) |")
        for case in ORDER:
            folder = os.path.join(base, case)
            if not os.path.isdir(folder):
                continue
            obs = read_observables(folder)
            n = min(len(obs["t"]), len(ref["t"]))
            if not np.allclose(obs["t"][:n], ref["t"][:n], rtol=0, atol=1e-12):
                raise SystemExit(f"{case}: output times differ from the reference's")
            cells = []
            for q in QUANTITIES:
                a, b = obs[q][1:n], ref[q][1:n]  # row 0 is the common start
                scale = np.abs(ref[q][1:n]) if q != "lz" else np.max(np.abs(ref[q]))
                d = np.max(np.abs(a - b) / np.maximum(scale, 1e-300))
                cells.append(f"{d:.1e}")
            w, ld = tim.get((rings, case), (float("nan"), ""))
            done = "" if n == len(ref["t"]) else f" (of {len(ref['t'])})"
            lines.append(f"| {case} | {n}{done} | " + " | ".join(cells)
                         + f" | {obs['l'][n - 1]:.8f} | {steps(folder)} | {w:.0f} ({ld}) |")
        lines.append("")
    text = "\n".join(lines)
    with open(os.path.join(RES, "summary.md"), "w") as f:
        f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
