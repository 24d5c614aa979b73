#!/usr/bin/env python3
"""Independent check of `lamina eval`: every kernel evaluated in 40-digit arithmetic (mpmath)
straight from the paper's formulas (no series, no branch switches), compared with the
program's float64 output.

Points: 300 sources, uniform in [-1,1]^2 x [-0.05,0.05], plus near-coincident pairs at
separations 1e-6 .. 1e-1 (so every branch of every kernel is hit: r = 0 self terms, series,
closed form, Oseen/dipole regimes), and 40 separate targets.

Usage: python3 validation/kernels/check_eval.py [path/to/lamina]  -> prints and writes results.csv
"""
import csv, os, subprocess, sys, tempfile
import numpy as np
import mpmath as mp

mp.mp.dps = 40
LAMINA = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "../../target/release/lamina")
HERE = os.path.dirname(os.path.abspath(__file__))

def oseen(d, f):
    r = mp.sqrt(sum(x * x for x in d))
    if r == 0:
        return [mp.mpf(0)] * 3
    fd = sum(a * b for a, b in zip(f, d))
    return [(f[i] / r + d[i] * fd / r**3) / (8 * mp.pi) for i in range(3)]

def regularized(k):
    def g(d, f):
        r = mp.sqrt(sum(x * x for x in d))
        if r == 0:
            return [k / (2 * mp.pi**1.5) * fi for fi in f]
        fd = sum(a * b for a, b in zip(f, d))
        e1 = mp.erf(k * r) / (8 * mp.pi * r)
        e2 = k * mp.exp(-(k * r) ** 2) / (4 * mp.pi**1.5)
        return [e1 * (f[i] + d[i] * fd / r**2) + e2 * (f[i] - d[i] * fd / r**2) for i in range(3)]
    return g

def brinkman(alpha, kself):
    def g(d, f):
        r = mp.sqrt(sum(x * x for x in d))
        if r == 0:
            return [kself / (2 * mp.pi**1.5) * fi for fi in f]
        R = alpha * r
        fd = sum(a * b for a, b in zip(f, d))
        A = 1 - (1 + R) * mp.exp(-R)
        C = (1 + R + R * R) * mp.exp(-R) - 1
        pre = 2 / (8 * mp.pi * alpha**2 * r**3)
        return [pre * (2 * A * d[i] * fd / r**2 + C * (f[i] - d[i] * fd / r**2)) for i in range(3)]
    return g

def reference(g, targets, points, forces):
    P = [[mp.mpf(float(x)) for x in p] for p in points]
    F = [[mp.mpf(float(x)) for x in f] for f in forces]
    out = np.zeros((len(targets), 3))
    for t_i, t in enumerate(targets):
        T = [mp.mpf(float(x)) for x in t]
        acc = [mp.mpf(0)] * 3
        for p, f in zip(P, F):
            u = g([T[0] - p[0], T[1] - p[1], T[2] - p[2]], f)
            acc = [a + b for a, b in zip(acc, u)]
        out[t_i] = [float(a) for a in acc]
    return out

def main():
    rng = np.random.default_rng(2026)
    n = 300
    p = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-0.05, 0.05, n)])
    for i, sep in enumerate(np.logspace(-6, -1, 20)):
        d = rng.normal(size=3); d /= np.linalg.norm(d)
        p[2 * i + 1] = p[2 * i] + sep * d
    f = rng.uniform(-1, 1, (n, 3))
    t = np.column_stack([rng.uniform(-1.5, 1.5, 40), rng.uniform(-1.5, 1.5, 40), rng.uniform(-0.5, 0.5, 40)])
    t[:5] = p[:5] + 1e-4 * rng.normal(size=(5, 3))
    cases = [
        ("oseen", [], oseen),
        ("regularized", ["--kappa", "40"], regularized(mp.mpf(40))),
        ("regularized", ["--kappa", "3000"], regularized(mp.mpf(3000))),
        ("brinkman", ["--alpha", "0.3", "--kappa", "40"], brinkman(mp.mpf("0.3"), mp.mpf(40))),
        ("brinkman", ["--alpha", "30", "--kappa", "40"], brinkman(mp.mpf(30), mp.mpf(40))),
        ("brinkman", ["--alpha", "3000", "--kappa", "40"], brinkman(mp.mpf(3000), mp.mpf(40))),
    ]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ["p", "f", "t"]:
            np.save(os.path.join(tmp, name + ".npy"), {"p": p, "f": f, "t": t}[name])
        for kernel, extra, g in cases:
            for tgt in [False, True]:
                out = os.path.join(tmp, "v.npy")
                cmd = [LAMINA, "eval", "--kernel", kernel, *extra, "--points", f"{tmp}/p.npy", "--forces", f"{tmp}/f.npy", "--out", out]
                if tgt:
                    cmd += ["--targets", f"{tmp}/t.npy"]
                subprocess.run(cmd, check=True, capture_output=True)
                v = np.load(out)
                ref = reference(g, t if tgt else p, p, f)
                err = np.abs(v - ref)
                rel_max = float(np.max(err / np.maximum(np.abs(ref), 1e-300)))
                rel_l2 = float(np.linalg.norm(v - ref) / np.linalg.norm(ref))
                row = dict(kernel=kernel, params=" ".join(extra), targets="separate" if tgt else "self", n_targets=len(ref), rel_l2=f"{rel_l2:.3e}", max_rel_component=f"{rel_max:.3e}")
                print(row)
                rows.append(row)
                assert rel_l2 < 1e-12, row
    with open(os.path.join(HERE, "results.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader(); w.writerows(rows)

if __name__ == "__main__":
    main()
