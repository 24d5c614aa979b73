"""Quick start: a scene, a steady state with its stability, a branch of them, and a plot.

    pip install ./python matplotlib
    python python/examples/quick_start.py [--resolution 6] [--out branch.png]

The branch is the steady extension l of the disc against the capillary number Ca in planar
extension, each point a Newton solve from the flat rest state (`lamina.steady`), marked by its
stability (the rightmost eigenvalues of the Jacobian).
"""

import argparse

import numpy as np

import lamina


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--resolution", type=int, default=6)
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

    # steady states along Ca
    cas = np.linspace(0.05, 0.3, 8)
    ls, stable = [], []
    for ca in cas:
        st = lamina.steady(scene.copy().set("ca", float(ca)), eigs=3)
        ls.append(st.l if st.converged else np.nan)
        stable.append(bool(st.stability and st.stability["stable"]))
        print(f"Ca {ca:.3f}: {st.outcome}, l = {st.l:.5f}, {st.newton_steps} Newton steps, "
              f"eigenvalues {np.round(st.eigenvalues, 4) if st.eigenvalues is not None else '-'}")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return
    ls, stable = np.array(ls), np.array(stable)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(cas, ls, "-", color="0.6")
    ax.plot(cas[stable], ls[stable], "o", label="stable")
    ax.plot(cas[~stable], ls[~stable], "x", label="unstable")
    ax.set_xlabel("Ca")
    ax.set_ylabel("l (extent along the extension axis)")
    ax.set_title(f"disc, resolution {a.resolution}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"plot: {a.out}")


if __name__ == "__main__":
    main()
