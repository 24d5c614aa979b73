"""Bistability of a Yeoh disc (c = 2e-5) in planar extension at Ca = 0.33: collect the three runs
(prestretch at Ca = 0.40, compact start and stretched start at Ca = 0.33) into results/ and plot
l(t) for each (the stretched start's time axis continues the prestretch's)."""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "common"))
import post  # noqa: E402
import numpy as np  # noqa: E402
import matplotlib  # noqa: E402
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RUNS = [("prestretch_ca0.40", "prestretch, Ca = 0.40, from rest", "C7"),
        ("compact_ca0.33", "Ca = 0.33, start from rest (compact)", "C0"),
        ("stretched_ca0.33", "Ca = 0.33, start from the prestretched state", "C3"),
        ("stretched_ca0.33_7b2fd0a", "same, lamina 7b2fd0a (no recentring: failed on the x drift)", "C1"),
        ("compact_ca0.33_cont", "Ca = 0.33 compact, continued (fc24e4c, recentred)", "C9")]


def main():
    res = os.path.join(HERE, "results")
    os.makedirs(res, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.6))
    summary = []
    t_pre = 0.0
    t_compact = 0.0
    for name, label, col in RUNS:
        d = os.path.join(HERE, "runs", name)
        if not os.path.exists(os.path.join(d, "observables.csv")):
            continue
        obs = post.read_observables(d)
        man = post.read_manifest(d)
        post.thin_copy(d, os.path.join(res, f"observables_{name}.csv"))
        post.copy_manifest(d, os.path.join(res, f"manifest_{name}.json"))
        t, l = obs["t"], obs["l"]
        outcome = man.get("outcome", "running") if man.get("status") == "finished" else "running"
        if name.startswith("prestretch"):
            t_pre = t[-1]
        # the stretched start's own clock starts at 0 (or at the prestretch's end time, if lamina
        # continues the clock from init.from); plot it after the prestretch either way
        t_plot = t + (t_pre if name.startswith("stretched") and t[0] < 0.5 * t_pre else 0.0)
        if name == "compact_ca0.33_cont":
            t_plot = t + t_compact
        if name == "compact_ca0.33":
            t_compact = t[-1]
        sty = dict(ls="--", lw=1.0, zorder=3) if "7b2fd0a" in name else dict(lw=2.0)
        ax[0].plot(t_plot, l, color=col, label=f"{label}: {outcome}", **sty)
        ax[1].semilogy(t_plot, obs["resid"], color=col, label=label, **sty)
        summary.append([name, man.get("scene", {}).get("ca"), outcome, f"{t[0]:.4g}", f"{t[-1]:.4g}",
                        f"{l[0]:.4f}", f"{l[-1]:.4f}", f"{obs['resid'][-1]:.3e}",
                        f"{post.wall_time(man) or float('nan'):.1f}"])
    ax[0].set_xlabel(r"t  [1/$\dot\epsilon$] (stretched start: after the prestretch)")
    ax[0].set_ylabel("stretched length l (extent along x)")
    ax[0].set_title("Yeoh disc c = 2e-5, planar extension (paper Fig. 8d: bistable at Ca = 0.33)")
    ax[0].legend(fontsize=8, loc="center right")
    ax[1].axhline(1e-4, color="k", lw=0.5, ls="--")
    ax[1].set_xlabel("t")
    ax[1].set_ylabel("steady-state residual")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(res, "bistability.png"), dpi=110)
    with open(os.path.join(res, "summary.csv"), "w") as f:
        f.write("run,ca,outcome,t_start,t_end,l_start,l_end,resid_end,wall_s\n")
        for r in summary:
            f.write(",".join(str(v) for v in r) + "\n")
    for r in summary:
        print(r)


if __name__ == "__main__":
    main()
