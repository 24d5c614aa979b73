"""Speed of the Python binding: lamina.evaluate and Operator.apply against the time spent in
the library, and the binding's own overhead (python/README.md, "Speed").

    python python/benchmarks/speed.py [--rings 223] [--repeat 5] [--small-calls 3000] [--cli target/release/lamina]

Points: the nodes of a disc mesh (223 rings: 99,905 points, about 1e5), random forces, the
regularized kernel (kappa = 2.1842 / l_min, the paper's rule), FMM at tol 1e-6, all cores. The
"library" time of a call is measured inside the extension around the mobility's set-up and
application (`_lamina.evaluate`'s third value, `Operator.last_seconds`); the binding's overhead
is the rest of the call's wall time (argument parsing, array checks, the GIL, the result array).
The FMM operators start from an empty disk cache, so the first call computes them.
"""

import argparse
import os
import platform
import statistics
import subprocess
import tempfile
import time

import numpy as np

import lamina
from lamina import _lamina


def cpu():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def timed(f):
    t0 = time.perf_counter()
    r = f()
    return time.perf_counter() - t0, r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rings", type=int, default=223)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--small-calls", type=int, default=3000)
    ap.add_argument("--cli", default=None, help="the lamina binary, for `lamina eval` on the same points")
    a = ap.parse_args()
    lamina.set_fmm_cache(tempfile.mkdtemp(prefix="lamina-bench-cache-"))
    m = lamina.mesh("disc", a.rings)
    x = m.nodes
    f = np.random.default_rng(1).standard_normal(x.shape)
    kappa = 2.1842 / m.l_min
    n = len(x)
    rows = []
    print(f"# {n} points (disc, {a.rings} rings), regularized kernel, tol 1e-6, {os.cpu_count()} cores: {cpu()}")

    def ev():
        return _lamina.evaluate(x, f, "regularized", kappa, None, None, "fmm", 1e-6, None)

    w, (u, _, inner) = timed(ev)
    rows.append(("lamina.evaluate, first call (operators computed)", w, inner))
    warm = []
    for _ in range(a.repeat):
        w, (u2, _, inner) = timed(ev)
        warm.append((w, inner))
        assert np.array_equal(u, u2)
    w, inner = min(warm, key=lambda p: p[0])
    rows.append(("lamina.evaluate, warm (operators in memory; tree built per call)", w, inner))
    op = lamina.Operator(x, kappa=kappa, backend="fmm", tol=1e-6)
    op.apply(f)
    reps = []
    for _ in range(a.repeat):
        w, u3 = timed(lambda: op.apply(f))
        reps.append((w, op._op.last_seconds, op.stats["t_total"]))
    assert np.array_equal(u3, u)
    w, inner, t_fmm = min(reps, key=lambda p: p[0])
    rows.append(("Operator.apply, repeated (tree and operators kept)", w, inner))
    fs = np.stack([f] * 4)
    op.apply(fs)
    w4, _ = timed(lambda: op.apply(fs))
    rows.append(("Operator.apply, 4 right-hand sides in one call", w4, op._op.last_seconds))

    # small calls: 100 points, the direct sum
    xs, fs1 = x[:100].copy(), f[:100].copy()
    for _ in range(100):
        _lamina.evaluate(xs, fs1, "regularized", kappa, None, None, "direct", 1e-6, None)
    raw_over, raw_wall, pub_wall, op_over, op_wall, inners = [], [], [], [], [], []
    ops = lamina.Operator(xs, kappa=kappa, backend="direct")
    for _ in range(a.small_calls):  # interleaved, so that the machine's load hits all three alike
        t0 = time.perf_counter()
        _, _, inner = _lamina.evaluate(xs, fs1, "regularized", kappa, None, None, "direct", 1e-6, None)
        w = time.perf_counter() - t0
        raw_wall.append(w)
        raw_over.append(w - inner)
        inners.append(inner)
        t0 = time.perf_counter()
        lamina.evaluate(xs, fs1, kappa=kappa, backend="direct")
        pub_wall.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ops.apply(fs1)
        w = time.perf_counter() - t0
        op_wall.append(w)
        op_over.append(w - ops._op.last_seconds)
    med = statistics.median
    wrapper = med(pub_wall) - med(raw_wall)

    print()
    print("| call | wall (s) | in the library (s) | binding overhead |")
    print("|---|---|---|---|")
    for name, w, inner in rows:
        print(f"| {name} | {w:.3f} | {inner:.3f} | {(w - inner) / inner * 100:.2f} % ({(w - inner) * 1e3:.2f} ms) |")
    print(f"| FMM's own total of the repeated apply (`op.stats['t_total']`) | | {t_fmm:.3f} | |")
    print()
    print("| 100 points, direct sum (medians of %d interleaved calls) | wall (us) | binding overhead (us) |" % a.small_calls)
    print("|---|---|---|")
    print(f"| `_lamina.evaluate` (the extension; library time {med(inners)*1e6:.1f} us) | {med(raw_wall)*1e6:.1f} | {med(raw_over)*1e6:.1f} |")
    print(f"| `lamina.evaluate` (plus the Python wrapper: {wrapper*1e6:.1f} us) | {med(pub_wall)*1e6:.1f} | {(med(raw_over)+wrapper)*1e6:.1f} |")
    print(f"| `Operator.apply` | {med(op_wall)*1e6:.1f} | {med(op_over)*1e6:.1f} |")

    if a.cli:
        d = tempfile.mkdtemp(prefix="lamina-bench-")
        np.save(os.path.join(d, "x.npy"), x)
        np.save(os.path.join(d, "f.npy"), f)
        cmd = [a.cli, "--fmm-cache", os.path.join(d, "cache"), "eval", "--kernel", "regularized", "--kappa", repr(kappa),
               "--points", os.path.join(d, "x.npy"), "--forces", os.path.join(d, "f.npy"),
               "--out", os.path.join(d, "u.npy"), "--backend", "fmm", "--tol", "1e-6"]
        for label in ["first (operators computed, then cached on disk)", "second (operators from the disk cache)"]:
            w, r = timed(lambda: subprocess.run(cmd, capture_output=True, text=True, check=True))
            same = np.array_equal(np.load(os.path.join(d, "u.npy")), u)
            print(f"\n`lamina eval` {label}: wall {w:.3f} s (process, .npy I/O included); result bitwise equal: {same}")
            print("  " + r.stderr.strip().splitlines()[-1])


if __name__ == "__main__":
    main()
