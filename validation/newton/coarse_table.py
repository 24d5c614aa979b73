#!/usr/bin/env python3
"""The coarse-correction table of README.md from results/coarse/<case>.txt (coarse.sh)."""
import os
import re
import sys

R = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "coarse")
NODES = lambda n: 1 + 2 * n * (n + 1)  # generated disc


def coarse_rings(n, cap=300):
    r = n // 2
    while r >= 4 and NODES(r) > cap:
        r -= 1
    return r if r >= 4 else None


def read(case):
    p = os.path.join(R, case + ".txt")
    if not os.path.exists(p):
        return None
    t = open(p).read()
    m = re.search(r"(\d+) Newton steps, (\d+) GMRES iterations, (\d+) mobility applications", t)
    w = re.search(r"wall_s=([0-9.]+)", t)
    if not m:
        return None
    return [int(m.group(1)), int(m.group(2)), int(m.group(3)), float(w.group(1)) if w else float("nan")]


rows = []
for start in ("rest", "tilt"):
    for n in (10, 20, 40, 80):
        off, on = read(f"{start}-{n}-off"), read(f"{start}-{n}-on")
        if off is None and on is None:
            continue
        f = lambda v, k, fmt: (fmt.format(v[k]) if v else "not run")
        per = lambda v: f"{v[1] / v[0]:.1f}" if v else "not run"
        rc = coarse_rings(n)
        rows.append(
            f"| {start} | {n} ({NODES(n)}) | {rc} ({NODES(rc)}) | {f(off, 0, '{}')} / {f(on, 0, '{}')} | "
            f"{f(off, 1, '{}')} / {f(on, 1, '{}')} | {per(off)} / {per(on)} | {f(off, 2, '{}')} / {f(on, 2, '{}')} | "
            f"{f(off, 3, '{:.1f} s')} / {f(on, 3, '{:.1f} s')} |"
        )
print("\n".join(rows))
