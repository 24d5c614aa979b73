"""Critical Ca of a neo-Hookean disc in planar extension: collect runs/ca_*/ into results/
(thinned observables, manifests, summary.csv) and plot l(t) and the steady-state residual."""
import glob
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "common"))
import post  # noqa: E402
import numpy as np  # noqa: E402
import matplotlib  # noqa: E402
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    res = os.path.join(HERE, "results")
    os.makedirs(res, exist_ok=True)
    runs = sorted([p for p in glob.glob(os.path.join(HERE, "runs", "ca_*")) if os.path.isdir(p)], key=lambda p: float(p.rsplit("_", 1)[1]))
    rows = []
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.6))
    for i, d in enumerate(runs):
        if not os.path.exists(os.path.join(d, "observables.csv")):
            continue
        ca = float(d.rsplit("_", 1)[1])
        obs = post.read_observables(d)
        man = post.read_manifest(d)
        post.thin_copy(d, os.path.join(res, f"observables_ca{ca:.3f}.csv"))
        post.copy_manifest(d, os.path.join(res, f"manifest_ca{ca:.3f}.json"))
        t, l, resid = obs["t"], obs["l"], obs["resid"]
        if len(t) == 0:
            continue
        outcome = man.get("outcome", "running") if man.get("status") == "finished" else "running"
        wall = post.wall_time(man)
        cont = os.path.join(HERE, "runs", f"cont_ca{ca:g}")  # continuation from the final state
        if os.path.exists(os.path.join(cont, "observables.csv")):
            oc = post.read_observables(cont)
            mc = post.read_manifest(cont)
            post.thin_copy(cont, os.path.join(res, f"observables_ca{ca:.3f}_cont.csv"))
            post.copy_manifest(cont, os.path.join(res, f"manifest_ca{ca:.3f}_cont.json"))
            t = np.concatenate([t, oc["t"][1:] + t[-1]])
            l = np.concatenate([l, oc["l"][1:]])
            resid = np.concatenate([resid, oc["resid"][1:]])
            obs = dict(obs, ly=np.concatenate([obs["ly"], oc["ly"][1:]]),
                       step=np.concatenate([obs["step"], oc["step"][1:] + obs["step"][-1]]))
            oc_out = mc.get("outcome", "running") if mc.get("status") == "finished" else "running"
            outcome = f"{outcome}; continued: {oc_out}"
            wall = (wall or 0.0) + (post.wall_time(mc) or 0.0)
        rows.append(dict(ca=ca, outcome=outcome, t_end=t[-1], l_end=l[-1], resid_end=resid[-1],
                         ly_end=obs["ly"][-1], steps=int(obs["step"][-1]),
                         wall_s=wall, message=man.get("message", "")))
        c = f"C{i}"
        ax[0].plot(t, l, color=c, label=f"Ca = {ca:g}: {outcome}")
        ax[1].semilogy(t, resid, color=c, label=f"Ca = {ca:g}")
    ax[0].set_xlabel(r"t  [1/$\dot\epsilon$]")
    ax[0].set_ylabel("stretched length l (extent along x)")
    ax[0].set_title("neo-Hookean disc, planar extension (paper: Ca_c = 0.34)")
    ax[0].legend()
    ax[1].set_xlabel("t")
    ax[1].set_ylabel("steady-state residual (max node speed / rate R_max)")
    ax[1].axhline(1e-4, color="k", lw=0.5, ls="--")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(res, "critical_ca.png"), dpi=110)
    with open(os.path.join(res, "summary.csv"), "w") as f:
        f.write("ca,outcome,t_end,l_end,ly_end,resid_end,steps,wall_s\n")
        for r in rows:
            f.write(f"{r['ca']:g},{r['outcome']},{r['t_end']:.4g},{r['l_end']:.5f},{r['ly_end']:.5f},"
                    f"{r['resid_end']:.3e},{r['steps']},{r['wall_s'] if r['wall_s'] is None else round(r['wall_s'], 1)}\n")
    for r in rows:
        print(r)
    decay_rates(rows, res)


def decay_rates(rows, res):
    """For each steady run, the exponential decay rate of the steady-state residual over its last
    decade before the stop (1e-3 > resid > 1e-4): the slowest relaxation rate, which goes to zero
    at the saddle-node Ca_c."""
    out = []
    for r in rows:
        if not r["outcome"].startswith("steady"):
            continue
        obs = post.read_observables(os.path.join(HERE, "runs", f"ca_{r['ca']:g}"))
        t, re = obs["t"], obs["resid"]
        m = (re < 1e-3) & (re > 1e-4)
        if m.sum() < 5:
            continue
        lam = -np.polyfit(t[m], np.log(re[m]), 1)[0]
        out.append((r["ca"], lam, r["l_end"]))
    with open(os.path.join(res, "decay_rates.csv"), "w") as f:
        f.write("ca,residual_decay_rate,l_steady\n")
        for ca, lam, l in out:
            f.write(f"{ca:g},{lam:.5f},{l:.5f}\n")
    print("residual decay rates of the steady runs:", out)


if __name__ == "__main__":
    main()
