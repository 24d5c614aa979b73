"""Square orientation (neo-Hookean, Ca = 0.1, planar extension): from every frame of
runs/square_ca0.1_rot10/, track the material diagonals (the lines through opposite corner nodes)
and write results/orientation.csv (t, angle of the diagonal nearest the x axis, in degrees, the
other diagonal, l) and results/square_orientation.png (angle vs t, l vs t, initial and final
shapes)."""
import glob
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "common"))
sys.path.insert(0, os.path.join(HERE, "..", "model-validation"))
import post  # noqa: E402
import numpy as np  # noqa: E402
from postprocess_frames import frames  # noqa: E402
import matplotlib  # noqa: E402
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RUN = os.path.join(HERE, "runs", "square_ca0.1_rot10")
# continuation from RUN's final state (lamina fc24e4c, which recentres the sheet; RUN itself,
# lamina 7b2fd0a, failed at t = 42.6 when the unstable x-translation of the centroid grew)
CONT = RUN + "_cont"


def wrap90(a):
    """Angle of an undirected line, in (-90, 90]."""
    a = (a + 90.0) % 180.0 - 90.0
    return np.where(a == -90.0, 90.0, a)


def main():
    res = os.path.join(HERE, "results")
    os.makedirs(res, exist_ok=True)
    fr = frames(RUN)
    t_off = fr[-1][0] if fr else 0.0
    fr_c = [(t + t_off, x, tri) for t, x, tri in frames(CONT)][1:]
    fr = fr + fr_c
    if not fr:
        print("no frames in", RUN)
        return
    t0, x0, _ = fr[0]
    c0 = x0.mean(axis=0)
    d0 = np.linalg.norm(x0[:, :2] - c0[:2], axis=1)
    corners = np.argsort(d0)[-4:]  # the 4 nodes farthest from the centre at the start
    ang = np.degrees(np.arctan2(x0[corners, 1] - c0[1], x0[corners, 0] - c0[0]))
    corners = corners[np.argsort(ang)]  # counter-clockwise: opposite corners are i and i + 2
    rows = []
    for t, x, tri in fr:
        p = x[corners]
        d1 = p[2] - p[0]
        d2 = p[3] - p[1]
        a1 = float(wrap90(np.degrees(np.arctan2(d1[1], d1[0]))))
        a2 = float(wrap90(np.degrees(np.arctan2(d2[1], d2[0]))))
        near, far = (a1, a2) if abs(a1) <= abs(a2) else (a2, a1)
        rows.append((t, near, far, x[:, 0].max() - x[:, 0].min(), x[:, 1].max() - x[:, 1].min()))
    rows = np.array(rows)
    np.savetxt(os.path.join(res, "orientation.csv"), rows, delimiter=",", fmt="%.6g",
               header="t,diag_angle_nearest_x_deg,other_diag_angle_deg,lx,ly", comments="")
    man = post.read_manifest(RUN)
    post.thin_copy(RUN, os.path.join(res, "observables.csv"))
    post.copy_manifest(RUN, os.path.join(res, "manifest.json"))
    obs = post.read_observables(RUN)
    if os.path.exists(os.path.join(CONT, "observables.csv")):
        post.thin_copy(CONT, os.path.join(res, "observables_cont.csv"))
        post.copy_manifest(CONT, os.path.join(res, "manifest_cont.json"))
        oc = post.read_observables(CONT)
        obs = {k: np.concatenate([obs[k], oc[k] + (t_off if k == "t" else 0.0)]) for k in ("t", "l", "ly")}
        mc = post.read_manifest(CONT)
        man = dict(man, outcome=f"{man.get('outcome')} at t = {t_off:g} (x drift), continued: "
                   f"{mc.get('outcome', 'running') if mc.get('status') == 'finished' else 'running'}")
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    ax[0].plot(rows[:, 0], rows[:, 1], "o-", ms=3, label="diagonal nearest x")
    ax[0].plot(rows[:, 0], rows[:, 2], "s-", ms=3, label="other diagonal")
    ax[0].axhline(0, color="k", lw=0.5)
    ax[0].set_xlabel(r"t  [1/$\dot\epsilon$]")
    ax[0].set_ylabel("angle of the material diagonal from x [deg]")
    ax[0].set_title("neo-Hookean square, planar extension, Ca = 0.1")
    ax[0].legend()
    ax[1].plot(obs["t"], obs["l"], label="l (extent along x)")
    ax[1].plot(obs["t"], obs["ly"], label="extent along y")
    ax[1].axhline(2 * np.sqrt(2), color="k", lw=0.5, ls="--", label=r"$2\sqrt{2}$ (rest diagonal)")
    ax[1].set_xlabel("t")
    ax[1].legend()
    ax[1].set_title(f"outcome: {man.get('outcome', 'running')}")
    for (t, x, tri), st in ((fr[0], "C0"), (fr[-1], "C3")):
        x = x - x.mean(axis=0)  # centred (the 7b2fd0a run drifted along x)
        ax[2].triplot(x[:, 0], x[:, 1], tri, color=st, lw=0.2)
        ax[2].plot([], [], color=st, label=f"t = {t:g}")
    ax[2].set_aspect("equal")
    ax[2].legend()
    ax[2].set_title("initial and last frame, centred (x-y)")
    fig.tight_layout()
    fig.savefig(os.path.join(res, "square_orientation.png"), dpi=110)
    print("last:", rows[-1], man.get("outcome"), man.get("wall_time_s"))


if __name__ == "__main__":
    main()
