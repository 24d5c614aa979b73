"""A sweep of steady states over processes with concurrent.futures.

    python python/examples/sweep_processes.py [--workers 2] [--resolution 6]

Each worker process solves one capillary number at a time. The threads-per-worker rule: give
each worker `threads = cores // workers` (here through `lamina.steady(..., threads=...)`), so
that workers x threads does not exceed the cores; more threads than cores only slows every
worker down. Results do not depend on the thread count, so the split changes only the time.
"""

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import lamina


def solve(args):
    ca, resolution, threads = args
    scene = lamina.Scene().set("sheet.resolution", resolution).set("ca", ca)
    st = lamina.steady(scene, eigs=2, threads=threads)
    return ca, st.outcome, st.l, st.stability["describe"] if st.stability else "-"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--resolution", type=int, default=6)
    a = ap.parse_args()
    threads = max(1, (os.cpu_count() or 1) // a.workers)
    cas = [0.05, 0.1, 0.15, 0.2, 0.25, 0.3]
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        for ca, outcome, l, stability in pool.map(solve, [(c, a.resolution, threads) for c in cas]):
            print(f"Ca {ca:.2f}: {outcome:9s} l = {l:.5f}  {stability}")


if __name__ == "__main__":
    main()
