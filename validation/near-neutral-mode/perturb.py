#!/usr/bin/env python3
"""Write a copy of a steady run folder's checkpoint.json whose sheet has a smooth out-of-plane
displacement z += eps * f(x, y) added (f a fixed mix of low-order polynomials in the sheet's
coordinates scaled to [-1, 1], max |f| = 1), so that a time-stepped run started from it
(`init.from`) leaves the invariant plane z = 0 along every low out-of-plane mode.

usage: perturb.py SRC_RUN_DIR DST_DIR EPS
"""
import json
import os
import sys

src, dst, eps = sys.argv[1], sys.argv[2], float(sys.argv[3])
ck = json.load(open(os.path.join(src, "checkpoint.json")))
x = ck["x"]
xs = [p[0] for p in x]
ys = [p[1] for p in x]
cx, cy = sum(xs) / len(xs), sum(ys) / len(ys)
ax = max(abs(v - cx) for v in xs)
ay = max(abs(v - cy) for v in ys)


def f(px, py):
    u, v = (px - cx) / ax, (py - cy) / ay
    return 0.3 + 0.5 * u + 0.4 * v + u * u - 0.6 * v * v + 0.8 * u * v + 0.3 * u ** 3 - 0.4 * u * v * v + 0.5 * u * u * v


fs = [f(p[0], p[1]) for p in x]
m = max(abs(v) for v in fs)
for p, v in zip(x, fs):
    p[2] += eps * v / m
# a checkpoint that init.from accepts (a steady run's has h = 0 and frames past t = 0 with
# lamina before the fix in src/steady.rs; harmless afterwards)
ck["h"] = ck["h"] if ck.get("h", 0) > 0 else 5e-4
ck["frames"] = []
ck["x_out"] = None
os.makedirs(dst, exist_ok=True)
json.dump(ck, open(os.path.join(dst, "checkpoint.json"), "w"))
print(f"{dst}/checkpoint.json: {len(x)} nodes, z += {eps} f, max |f| = 1")
