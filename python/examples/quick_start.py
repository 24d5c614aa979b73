"""Quick start: a scene, a velocity evaluation, a steady state with its stability, and a branch
of steady states through its fold, plotted.

    pip install ./python matplotlib
    python python/examples/quick_start.py [--resolution 4] [--out branch.png]

The branch is the disc's steady extension l against the capillary number Ca in planar
extension, followed by pseudo-arclength continuation (`lamina.follow`, as `lamina continue`)
through the fold where the compact branch turns back, each point marked stable or unstable by
the rightmost eigenvalues of the Jacobian.
"""

import argparse

import numpy as np

import lamina


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--resolution", type=int, default=4)
    ap.add_argument("--out", default="branch.png")
    a = ap.parse_args()

    # a scene: the built-in default (the paper's disc in planar extension) with keys set
    scene = lamina.Scene()
    scene["sheet.resolution"] = a.resolution
    print(f"Ca = {scene['ca']}, shape {scene['sheet.shape']}, flow {scene['flow.kind']}")

    # the velocities that unit forces along x induce on the rest mesh (regularized Stokeslet)
    mesh = scene.mesh()
    u = lamina.evaluate(mesh.nodes, np.tile([1.0, 0.0, 0.0], (len(mesh.nodes), 1)), kappa=2.1842 / mesh.l_min)
    print(f"{len(mesh.nodes)} nodes; mean velocity {u.mean(axis=0)}")

    # one steady state with its stability
    st = lamina.steady(scene.copy().set("ca", 0.3), eigs=3)
    print(f"Ca 0.3: {st.outcome}, l = {st.l:.5f}, {st.stability['describe']}")

    # the branch through the fold
    b = lamina.follow(scene, "ca", start=0.3, stop=0.45, ds=0.05, ds_max=0.3, eigs=3, branches=1)
    for f in b.folds:
        print(f"fold at Ca = {f['param']:.7f}, l = {f['l']:.4f}")
    print(f"{len(b.param)} points; {'; '.join(b.messages)}")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for k in np.unique(b.branch):  # the points come in the order accepted: draw each branch by l
        on = np.flatnonzero(b.branch == k)
        on = on[np.argsort(b.l[on])]
        ax.plot(b.param[on], b.l[on], "-", color="0.6")
    stable = b.unstable == 0
    ax.plot(b.param[stable], b.l[stable], "o", ms=4, label="stable")
    ax.plot(b.param[~stable], b.l[~stable], "x", ms=5, label="unstable")
    ax.plot([f["param"] for f in b.folds], [f["l"] for f in b.folds], "k*", ms=10, label="folds")
    ax.set_xlabel("Ca")
    ax.set_ylabel("l (extent along the extension axis)")
    ax.set_title(f"disc, resolution {a.resolution}, planar extension")
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"plot: {a.out}")


if __name__ == "__main__":
    main()
