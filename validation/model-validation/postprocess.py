"""Post-process the lamina elastic runs of the model validation (disc, Ca = 0.01, biaxial):
read each run's last frame (node positions and nodal forces on the fluid), evaluate the
perturbation velocity sum_j G_k(x - x_j) F_j along the line through [1, 1, 100] with the numpy
regularized Stokeslet (stokeslet.py, same kappa as the run), and compare with the analytic rigid
disc (analytic.py) of radius 1, and of the deformed disc's mean rim radius m (u_p(x; m) =
m U(x / m), the rigid solution of a disc of that size).

Writes elastic_profiles.csv, elastic_summary.csv, results/ (thinned observables, manifests).
Usage: python3 postprocess.py   (reads runs/rings_*/)
"""
import csv
import glob
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "common"))
import post  # noqa: E402
import numpy as np  # noqa: E402
import analytic  # noqa: E402
import stokeslet  # noqa: E402
from rigid_limit import R_LINE  # noqa: E402


def read_vtp(path):
    s = open(path).read()

    def arr(name):
        m = re.search(r'Name="%s"[^>]*>(.*?)</DataArray>' % name, s, re.S)
        return np.array(m.group(1).split(), float).reshape(-1, 3)

    m = re.search(r"<Points>\s*<DataArray[^>]*>(.*?)</DataArray>", s, re.S)
    x = np.array(m.group(1).split(), float).reshape(-1, 3)
    return x, arr("velocity"), arr("force")


def lamina_eval(x, F, k, targets):
    """The same sum with `lamina eval` (independent of stokeslet.py); None when no binary."""
    import shutil
    import subprocess
    import tempfile
    exe = os.environ.get("LAMINA") or shutil.which("lamina")
    if not exe:
        cand = os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release", "lamina")
        exe = cand if os.path.exists(cand) else None
    if not exe:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        for name, a in (("p", x), ("f", F), ("t", targets)):
            np.save(os.path.join(tmp, name + ".npy"), np.ascontiguousarray(a, dtype=np.float64))
        subprocess.check_call([exe, "eval", "--kernel", "regularized", "--kappa", repr(k), "--points",
                               os.path.join(tmp, "p.npy"), "--forces", os.path.join(tmp, "f.npy"), "--targets",
                               os.path.join(tmp, "t.npy"), "--out", os.path.join(tmp, "v.npy"), "--threads", "1"],
                              stdout=subprocess.DEVNULL)
        return np.load(os.path.join(tmp, "v.npy"))


def last_frame(run_dir):
    pvd = open(os.path.join(run_dir, "sheet.pvd")).read()
    items = re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', pvd)
    t, f = max(((float(a), b) for a, b in items), key=lambda p: p[0])
    return t, os.path.join(run_dir, f)


def main():
    runs = sorted((d for d in glob.glob(os.path.join(HERE, "runs", "rings_*")) if os.path.isdir(d)),
                  key=lambda p: int(p.rsplit("_", 1)[1]))
    prof_rows, summ_rows = [], []
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    for d in runs:
        man = post.read_manifest(d)
        if man.get("status") != "finished":
            print("skip (not finished):", d)
            continue
        rings = int(d.rsplit("_", 1)[1])
        post.thin_copy(d, os.path.join(HERE, "results", f"observables_rings{rings}.csv"))
        post.copy_manifest(d, os.path.join(HERE, "results", f"manifest_rings{rings}.json"))
        k = man["scene"]["hydro"]["kappa"]
        t, fr = last_frame(d)
        x, v, F = read_vtp(fr)
        c = x.mean(axis=0)
        x = x - c
        rim = np.hypot(x[:, 0], x[:, 1])
        m = rim.max()  # deformed disc radius (the rim ring; biaxial keeps it circular)
        up = stokeslet.velocity(analytic.line_points(R_LINE), x, F, k)
        nn = np.linalg.norm(up, axis=1)
        ul = lamina_eval(x, F, k, analytic.line_points(R_LINE))
        eval_diff = float(np.max(np.abs(ul - up)) / np.max(np.abs(up))) if ul is not None else float("nan")
        ua1 = np.linalg.norm(analytic.u_pert(analytic.line_points(R_LINE)), axis=1)
        uam = m * np.linalg.norm(analytic.u_pert(analytic.line_points(R_LINE) / m), axis=1)
        S = float(np.sum(x[:, 0] * F[:, 0]))
        S_a = -16.0 / 3.0
        # on-axis Z = 2
        z2 = np.array([[0.0, 0.0, 2.0]])
        uz2 = stokeslet.velocity(z2, x, F, k)[0, 2]
        uz2_1 = analytic.u_pert(z2)[0, 2]
        uz2_m = m * analytic.u_pert(z2 / m)[0, 2]
        i10 = int(np.argmin(np.abs(R_LINE - 10.0)))
        obs = post.read_observables(d)
        for r, a, b, bm in zip(R_LINE, nn, ua1, uam):
            prof_rows.append([f"rings {rings}", rings, len(x), f"{r:.6g}", f"{a:.8e}", f"{b:.8e}", f"{(a - b) / b:.6e}",
                              f"{bm:.8e}", f"{(a - bm) / bm:.6e}"])
        summ_rows.append([rings, len(x), f"{man['l_min']:.6g}", f"{k:.6g}", man.get("outcome"), f"{t:.4g}",
                          f"{m:.6f}", f"{S:.6f}", f"{(S - S_a) / S_a:.5f}", f"{(S - S_a * m**3) / (S_a * m**3):.5f}",
                          f"{(uz2 - uz2_1) / uz2_1:.5f}", f"{(uz2 - uz2_m) / uz2_m:.5f}",
                          f"{(nn[i10] - ua1[i10]) / ua1[i10]:.5f}", f"{(nn[i10] - uam[i10]) / uam[i10]:.5f}",
                          f"{np.abs(v).max():.3e}", f"{obs['resid'][-1]:.3e}", f"{eval_diff:.2e}", f"{post.wall_time(man):.1f}"])
        print(summ_rows[-1])
    with open(os.path.join(HERE, "elastic_profiles.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run", "rings", "N", "r", "vp_norm_num", "vp_norm_analytic", "rel_err",
                    "vp_norm_analytic_m", "rel_err_m"])
        w.writerows(prof_rows)
    with open(os.path.join(HERE, "elastic_summary.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rings", "N", "h=l_min", "kappa", "outcome", "t_end", "rim_radius_m",
                    "Sxx=sum_xFx", "Sxx_rel_err", "Sxx_rel_err_vs_m^3", "uz_rel_err(Z=2)", "uz_rel_err_m(Z=2)",
                    "vp_rel_err(r=10)", "vp_rel_err_m(r=10)", "max_node_speed", "resid_end",
                    "numpy_vs_lamina_eval_max_rel_diff", "wall_s"])
        w.writerows(summ_rows)


if __name__ == "__main__":
    main()
