#!/usr/bin/env python3
"""Tables of the mesh-convergence study from results/<case>/ (standard library only).

Usage: python3 table.py RESULTS_DIR > table.md   (also writes RESULTS_DIR/summary.csv)

Cases: tilt-N (imex from init.rotate=[30,15,0], then Newton), rest-N (Newton from rest,
kappa l_min = 2.1842), kfix-N (Newton from rest, kappa = 43.684), restfmm-N (rest-N, FMM),
newton-N (Newton straight from the tilted start).
For each series and quantity: the steady values, and for every three consecutive meshes the
observed order p (h ~ 1/rings; the ratios are not exactly constant, so p solves
(q1 - q2)/(q2 - q3) = (h1^p - h2^p)/(h2^p - h3^p) exactly; for a constant ratio r this is
p = log(|q1 - q2| / |q2 - q3|) / log r), the Richardson value q3 + (q3 - q2)/((h2/h3)^p - 1)
and its error bar |q_R - q3| (the distance to the finest value of the triplet; the GCI with
safety factor 1.25 is 1.25 times that).
"""
import csv
import json
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from orders import observed_order  # noqa: E402

QUANTITIES = ["l", "e_elastic", "dipole_xx", "dipole_yy"]
CHECKS = ["lz", "mirror_x", "mirror_y", "theta", "dipole_zz", "dipole_xy"]
SERIES = {
    "tilt": "A-tilt: kappa l_min = 2.1842, imex from init.rotate=[30,15,0] to t=12, then Newton --dt0 1e6",
    "rest": "A-rest: kappa l_min = 2.1842, Newton from the flat rest state (80, 113, 160 rings: the A-restseq states)",
    "kfix": "B: fixed kappa = 43.684 (the 20-ring value), Newton from the flat rest state",
    "restfmm": "A-rest with hydro.backend = fmm (tol 1e-6)",
    "seq": "A-seq: kappa l_min = 2.1842, mesh sequencing: Newton from the tilted start on the first mesh, then from the previous mesh's steady state (sequence.sh)",
    "restseq": "A-restseq: kappa l_min = 2.1842, mesh sequencing from the flat rest state (START=rest sequence.sh)",
    "kseq": "B-seq: fixed kappa = 43.684, mesh sequencing from the flat rest state (KAPPA=43.684 START=rest sequence.sh)",
    "k2seq": "B2-seq: fixed kappa = 21.842 (the 10-ring value), mesh sequencing from the flat rest state (SERIES=k2seq KAPPA=21.842 START=rest sequence.sh)",
    "k2ca25seq": "B2-seq at Ca = 0.25: fixed kappa = 21.842 (the 10-ring value), below its fold at every mesh (Ca_c -> 0.286, ../fold-convergence), mesh sequencing from the flat rest state (SERIES=k2ca25seq KAPPA=21.842 START=rest CA=0.25 sequence.sh)",
    "ca25seq": "A-restseq at Ca = 0.25: kappa l_min = 2.1842, mesh sequencing from the flat rest state, the blob-rule partner of B2 at Ca = 0.25 (SERIES=ca25seq START=rest CA=0.25 sequence.sh)",
    "newton": "A-newton: kappa l_min = 2.1842, Newton straight from init.rotate=[30,15,0] (FMM tol 1e-6 from 56 rings)",
}


def last_row(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return rows[-1] if rows else None


def load(results):
    cases = {}
    for name in sorted(os.listdir(results)):
        d = os.path.join(results, name)
        if not os.path.isdir(d) or "-" not in name:
            continue
        kind, n = name.rsplit("-", 1)
        if not n.isdigit():
            continue
        c = {"kind": kind, "rings": int(n), "nodes": 2 * int(n) * (int(n) + 1) + 1}
        obs = os.path.join(d, "newton", "observables.csv")
        if not os.path.exists(obs):
            continue
        row = last_row(obs)
        c["final"] = {k: float(v) for k, v in row.items()}
        with open(os.path.join(d, "newton", "newton.csv")) as f:
            nrows = list(csv.DictReader(f))
        c["newton_steps"] = int(nrows[-1]["iter"])
        c["newton_resid"] = float(nrows[-1]["residual"])
        c["gmres"] = sum(int(r["gmres_iters"]) for r in nrows)
        try:
            with open(os.path.join(d, "newton", "manifest.json")) as f:
                m = json.load(f)
            c["outcome"] = m.get("outcome", {}).get("kind", m.get("outcome")) if isinstance(m.get("outcome"), dict) else m.get("outcome")
        except (OSError, ValueError):
            c["outcome"] = None
        imex = os.path.join(d, "imex", "observables.csv")
        if os.path.exists(imex):
            r = last_row(imex)
            c["imex_end"] = {k: float(v) for k, v in r.items()}
        cases[name] = c
    return cases


def timings(results):
    t = {}
    p = os.path.join(results, "timings.csv")
    if os.path.exists(p):
        with open(p) as f:
            for r in csv.DictReader(f):
                t[(r["case"], r["stage"])] = r  # the last line of a case/stage wins
    return t


def order(h, q):
    """Observed order from three values at h1 > h2 > h3; None if not monotone."""
    return observed_order(h, q, 1e-3, 12.0)


def fmt(x, digits=7):
    return f"{x:.{digits}g}"


def main():
    results = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "results")
    cases = load(results)
    # the from-rest series continues with the sequenced from-rest states on the meshes that
    # rest-N lacks (the same state: restseq-40 = rest-40 to all digits printed, restseq-80 =
    # the stalled rest-80's l to 5e-8)
    have = {c["rings"] for c in cases.values() if c["kind"] == "rest"}
    for name, c in list(cases.items()):
        if c["kind"] == "restseq" and c["rings"] not in have:
            cases["rest-" + str(c["rings"]) + "-from-" + name] = dict(c, kind="rest")
    tim = timings(results)
    out = []
    summary = []
    for kind, title in SERIES.items():
        rows = sorted((c for c in cases.values() if c["kind"] == kind), key=lambda c: c["rings"])
        if not rows:
            continue
        out.append(f"### Series {title}\n")
        hdr = "| rings | nodes | " + " | ".join(QUANTITIES) + " | lz | mirror_x | Newton steps | residual |"
        out.append(hdr)
        out.append("|" + "---|" * (hdr.count("|") - 1))
        for c in rows:
            f = c["final"]
            out.append(
                f"| {c['rings']} | {c['nodes']} | "
                + " | ".join(fmt(f[k], 9) for k in QUANTITIES)
                + f" | {f['lz']:.1e} | {f['mirror_x']:.1e} | {c['newton_steps']} | {c['newton_resid']:.1e} |"
            )
            summary.append(
                {"case": f"{kind}-{c['rings']}", "rings": c["rings"], "nodes": c["nodes"],
                 **{k: f[k] for k in QUANTITIES + CHECKS},
                 "newton_steps": c["newton_steps"], "newton_residual": c["newton_resid"],
                 "gmres_total": c["gmres"],
                 "imex_end_lz": c.get("imex_end", {}).get("lz", ""),
                 "imex_end_l": c.get("imex_end", {}).get("l", ""),
                 "imex_steps": c.get("imex_end", {}).get("step", ""),
                 "wall_imex_s": tim.get((f"{kind}-{c['rings']}", "imex"), {}).get("wall_s", ""),
                 "wall_newton_s": tim.get((f"{kind}-{c['rings']}", "newton"), {}).get("wall_s", "")})
        out.append("")
        if len(rows) >= 3:
            out.append("Observed orders and Richardson values (three consecutive meshes):\n")
            out.append("| quantity | meshes | p | Richardson | error bar abs(q_R - q_finest) | rel. |")
            out.append("|---|---|---|---|---|---|")
            for k in QUANTITIES:
                for i in range(len(rows) - 2):
                    tri = rows[i:i + 3]
                    h = [1.0 / c["rings"] for c in tri]
                    q = [c["final"][k] for c in tri]
                    p = order(h, q)
                    mesh = "/".join(str(c["rings"]) for c in tri)
                    if p is None:
                        out.append(f"| {k} | {mesh} | not monotone | | | |")
                        continue
                    qr = q[2] + (q[2] - q[1]) / ((h[1] / h[2]) ** p - 1)
                    e = abs(qr - q[2])
                    out.append(f"| {k} | {mesh} | {p:.2f} | {fmt(qr, 9)} | {e:.1e} | {e / abs(qr):.1e} |")
            out.append("")
    # the mesh-orientation error: from rest minus tilted, on the meshes that have both
    rest = {c["rings"]: c for c in cases.values() if c["kind"] == "rest"}
    tilt = {c["rings"]: c for c in cases.values() if c["kind"] == "tilt"}
    both = sorted(set(rest) & set(tilt))
    if both:
        out.append("### Difference rest-N minus tilt-N (the mesh-orientation error)\n")
        out.append("| rings | " + " | ".join(f"d {k}" for k in QUANTITIES) + " | tilt mirror_x |")
        out.append("|" + "---|" * (len(QUANTITIES) + 2))
        for n in both:
            out.append(f"| {n} | " + " | ".join(f"{rest[n]['final'][k] - tilt[n]['final'][k]:.4e}" for k in QUANTITIES)
                       + f" | {tilt[n]['final']['mirror_x']:.1e} |")
        out.append("")
        out.append("Order of that difference from two consecutive meshes, log(d1/d2)/log(n2/n1):\n")
        out.append("| meshes | " + " | ".join(QUANTITIES) + " |")
        out.append("|" + "---|" * (len(QUANTITIES) + 1))
        for a, b in zip(both, both[1:]):
            cells = []
            for k in QUANTITIES:
                d1 = rest[a]["final"][k] - tilt[a]["final"][k]
                d2 = rest[b]["final"][k] - tilt[b]["final"][k]
                cells.append(f"{math.log(d1 / d2) / math.log(b / a):.2f}" if d1 * d2 > 0 else "sign change")
            out.append(f"| {a}/{b} | " + " | ".join(cells) + " |")
        out.append("")
    # timings
    if tim:
        out.append("### Wall times (loaded machine; threads and 1-minute load average at start per line)\n")
        out.append("| case | stage | rings | nodes | backend | wall s | threads | load at start |")
        out.append("|---|---|---|---|---|---|---|---|")
        for (c, s), r in sorted(tim.items(), key=lambda kv: (kv[1]["case"].rsplit("-", 1)[0], int(kv[1]["rings"]), kv[1]["stage"])):
            out.append(f"| {c} | {s} | {r['rings']} | {2 * int(r['rings']) * (int(r['rings']) + 1) + 1} | {r['backend']} | {r['wall_s']} | {r['threads']} | {r['load_1min_at_start']} |")
        out.append("")
    print("\n".join(out))
    if summary:
        keys = list(summary[0].keys())
        with open(os.path.join(results, "summary.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            for s in summary:
                w.writerow(s)


if __name__ == "__main__":
    main()
