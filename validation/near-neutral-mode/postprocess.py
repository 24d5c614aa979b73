#!/usr/bin/env python3
"""The near-neutral eigenvalue at Ca = 0.30 (neo-Hookean disc, 20 rings), against the time-stepped
run from a perturbed Newton state. Rates (least-squares slopes of ln|quantity| over time windows):
- out of plane: `mirror_z` (odd area moments in z: any out-of-plane displacement, rigid tilt
  included) and `deflection` (largest distance from the principal plane: the tilt removed);
- in plane, mirror-odd: `mirror_x` (odd moments in x);
- the material-rotation amplitude a(t) of results/rotation_mode.csv (rotation_mode.py).
Compared with results/steady_ca0.30/eigenvalues.csv. Plain Python; writes results/rates.csv and
results/rates.svg."""
import csv
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))
RES = os.path.join(HERE, "results")


def fit(ts, ys):
    n = len(ts)
    mt, my = sum(ts) / n, sum(ys) / n
    b = sum((t - mt) * (y - my) for t, y in zip(ts, ys)) / sum((t - mt) ** 2 for t in ts)
    a = my - b * mt
    rms = math.sqrt(sum((a + b * t - y) ** 2 for t, y in zip(ts, ys)) / n)
    return b, rms


def main():
    rows = list(csv.DictReader(open(os.path.join(RES, "observables.csv"))))
    t = [float(r["t"]) for r in rows]
    series = {k: [abs(float(r[k])) for r in rows] for k in ("mirror_z", "deflection", "mirror_x")}
    eig = list(csv.DictReader(open(os.path.join(RES, "steady_ca0.30", "eigenvalues.csv"))))
    rot = list(csv.DictReader(open(os.path.join(RES, "rotation_mode.csv"))))
    tmax = t[-1]
    windows = {"mirror_z": [(2, 10), (10, 20), (20, 30)], "deflection": [(2, 7)],
               "mirror_x": [(30, 100), (100, 175), (175, tmax), (30, tmax)]}
    out = []
    for k, wins in windows.items():
        for a, b in wins:
            sel = [(ti, math.log(v)) for ti, v in zip(t, series[k]) if a - 1e-9 <= ti <= b + 1e-9 and v > 0]
            if len(sel) < 3:
                continue
            s, rms = fit([x for x, _ in sel], [y for _, y in sel])
            out.append({"quantity": k, "t_from": a, "t_to": b, "rate": f"{s:.6f}", "rms_ln": f"{rms:.1e}",
                        "points": len(sel)})
    sel = [(float(r["t"]), math.log(abs(float(r["a_rad"])))) for r in rot
           if float(r["t"]) >= 25 and float(r["unexplained_share"]) < 0.1]
    if len(sel) >= 2:
        s, rms = fit([x for x, _ in sel], [y for _, y in sel])
        out.append({"quantity": "material_rotation_amplitude", "t_from": sel[0][0], "t_to": sel[-1][0],
                    "rate": f"{s:.6f}", "rms_ln": f"{rms:.1e}", "points": len(sel)})
    for o in out:
        print(f"{o['quantity']:28s} t in [{o['t_from']:g}, {o['t_to']:g}]: rate {o['rate']} (rms ln {o['rms_ln']}, {o['points']} points)")
    for r in eig:
        print(f"eigenvalue {float(r['re']):+.7f}{float(r['im']):+.7f}i  out of plane {r.get('out_of_plane', '?')}"
              f"  material rotation {r.get('material_rotation', '?')}")
    for r in rot:
        print(f"t = {r['t']}: a = {r['a_rad']} rad, unexplained share of |x - x_steady| {r['unexplained_share']}")
    with open(os.path.join(RES, "rates.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(out[0].keys()))
        w.writeheader()
        w.writerows(out)
    # plot ln of the three observables and |a|
    W, H, m = 760, 460, 70
    lo, hi = -12, -2
    X = lambda x: m + x / tmax * (W - 2 * m)  # noqa: E731
    Y = lambda y: H - m - (min(max(y, lo), hi) - lo) / (hi - lo) * (H - 2 * m)  # noqa: E731
    o = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
         f'<rect width="{W}" height="{H}" fill="white"/>',
         '<text x="380" y="20" text-anchor="middle" font-size="13">NH disc, Ca = 0.30, 20 rings: bs32 from the Newton state + z perturbation 1e-3 + noise</text>',
         f'<rect x="{m}" y="{m}" width="{W-2*m}" height="{H-2*m}" fill="none" stroke="black"/>']
    for e in range(lo, hi + 1, 2):
        o.append(f'<text x="{m-6}" y="{Y(e)+4:.1f}" text-anchor="end">1e{e}</text>')
    for k in range(6):
        x = tmax * k / 5
        o.append(f'<text x="{X(x):.1f}" y="{H-m+16}" text-anchor="middle">{x:.0f}</text>')
    o.append(f'<text x="{W/2}" y="{H-24}" text-anchor="middle">t (1/epsdot); machine: 2-core VM, loaded, 1 thread</text>')
    cols = {"mirror_z": "#1f77b4", "deflection": "#2ca02c", "mirror_x": "#d62728"}
    ly = m + 16
    for k, col in cols.items():
        pts = " ".join(f"{X(ti):.1f},{Y(math.log10(v)):.1f}" for ti, v in zip(t, series[k]) if v > 0)
        o.append(f'<polyline points="{pts}" fill="none" stroke="{col}" stroke-width="1.5"/>')
        o.append(f'<text x="{m+10}" y="{ly}" fill="{col}">{k}</text>')
        ly += 16
    rp = [(float(r["t"]), abs(float(r["a_rad"]))) for r in rot if float(r["a_rad"]) != 0]
    for ti, v in rp:
        o.append(f'<circle cx="{X(ti):.1f}" cy="{Y(math.log10(v)):.1f}" r="4" fill="none" stroke="black"/>')
    o.append(f'<text x="{m+10}" y="{ly}">o  |a|, material-rotation amplitude (rad), frames</text>')
    ly += 16
    lam = max(float(r["re"]) for r in eig)
    o.append(f'<text x="{m+10}" y="{ly}">rightmost eigenvalue (lamina steady --eigs 6): {lam:+.7f}</text>')
    o.append("</svg>")
    open(os.path.join(RES, "rates.svg"), "w").write("\n".join(o))


if __name__ == "__main__":
    main()
