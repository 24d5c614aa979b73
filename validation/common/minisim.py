"""A small, independent numpy implementation of the paper's model (for run-length estimates and
as a cross-check of lamina at coarse resolution; not a replacement for `lamina run`).

Disc mesh of the paper (centre + rings of 4 i nodes), Yeoh membrane force per linear triangle,
dihedral bending, regularized-Stokeslet direct sum, RK4.  Units of the paper (lengths in a, time in
1/epsdot, forces in eta epsdot a^2).

    python3 minisim.py --rings 10 --flow planar --ca 0.32 --c 0 --tmax 20 --out run.csv
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "model-validation"))
import stokeslet  # noqa: E402


def disc_mesh(rings):
    x = stokeslet.disc_nodes(rings)
    start = [0]
    for i in range(1, rings + 1):
        start.append(1 + 2 * i * (i - 1))
    tris = []
    # ring 1: fan around the centre
    for q in range(4):
        tris.append((0, 1 + q, 1 + (q + 1) % 4))
    for i in range(2, rings + 1):
        ni, no = 4 * (i - 1), 4 * i
        si, so = start[i - 1], start[i]
        p = q = 0
        while p < ni or q < no:
            # advance the ring whose next node comes first in angle
            a_in = (p + 1) / ni
            a_out = (q + 1) / no
            if q < no and (p >= ni or a_out <= a_in):
                tris.append((si + p % ni, so + q % no, so + (q + 1) % no))
                q += 1
            else:
                tris.append((si + p % ni, so + (q % no), si + (p + 1) % ni))
                p += 1
    t = np.array(tris)
    # orient counter-clockwise (normal +z)
    e1 = x[t[:, 1]] - x[t[:, 0]]
    e2 = x[t[:, 2]] - x[t[:, 0]]
    flip = np.cross(e1, e2)[:, 2] < 0
    t[flip] = t[flip][:, [0, 2, 1]]
    return x, t


def interior_edges(t):
    """(w1, u, v, w2): triangles (w1,u,v) and (w2,v,u) sharing edge u-v, both CCW."""
    d = {}
    for k, (a, b, c) in enumerate(t):
        for u, v, w in ((a, b, c), (b, c, a), (c, a, b)):
            d[(u, v)] = w
    out = []
    for (u, v), w1 in d.items():
        if (v, u) in d and u < v:
            out.append((w1, u, v, d[(v, u)]))
    return np.array(out)


def scatter(f, idx, vals):
    n = len(f)
    for c in range(3):
        f[:, c] += np.bincount(idx, weights=vals[:, c], minlength=n)


class Sheet:
    def __init__(self, x0, tris, ca, c=0.0, kb_hat=1e-3, flow="planar", kappa_lmin=2.1842):
        self.X0 = x0.copy()
        self.t = tris
        self.ca, self.c = ca, c
        self.kb = 1.5 * np.sqrt(3) * kb_hat
        self.flow = flow
        self.lmin = stokeslet.min_distance(x0)
        self.k = kappa_lmin / self.lmin
        X1, X2, X3 = (x0[tris[:, i]] for i in range(3))
        e1 = X2 - X1
        e1 /= np.linalg.norm(e1, axis=1)[:, None]
        n = np.cross(X2 - X1, X3 - X1)
        n /= np.linalg.norm(n, axis=1)[:, None]
        e2 = np.cross(n, e1)
        Dm = np.empty((len(tris), 2, 2))
        for j, E in enumerate((X2 - X1, X3 - X1)):
            Dm[:, 0, j] = np.einsum("ij,ij->i", E, e1)
            Dm[:, 1, j] = np.einsum("ij,ij->i", E, e2)
        self.A0 = 0.5 * np.abs(np.linalg.det(Dm))
        self.Dminv = np.linalg.inv(Dm)
        self.edges = interior_edges(tris)

    def vinf(self, x):
        if self.flow == "planar":
            return np.stack([x[:, 0], 0 * x[:, 1], -x[:, 2]], axis=1)
        return np.stack([0.5 * x[:, 0], 0.5 * x[:, 1], -x[:, 2]], axis=1)

    def membrane(self, x):
        t = self.t
        Ds = np.stack([x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]]], axis=2)  # (T,3,2)
        F = Ds @ self.Dminv
        C = np.transpose(F, (0, 2, 1)) @ F
        det = C[:, 0, 0] * C[:, 1, 1] - C[:, 0, 1] * C[:, 1, 0]
        I1 = C[:, 0, 0] + C[:, 1, 1] + 1 / det
        Wp = 0.5 + 3 * self.c * (I1 - 3) ** 2
        Cinv = np.stack([np.stack([C[:, 1, 1], -C[:, 0, 1]], -1), np.stack([-C[:, 1, 0], C[:, 0, 0]], -1)], 1) / det[:, None, None]
        S = 2 * Wp[:, None, None] * (np.eye(2)[None] - Cinv / det[:, None, None])
        P = F @ S  # (T,3,2)
        f2 = -self.A0[:, None] * np.einsum("tkj,tj->tk", P, self.Dminv[:, 0, :])
        f3 = -self.A0[:, None] * np.einsum("tkj,tj->tk", P, self.Dminv[:, 1, :])
        f = np.zeros_like(x)
        scatter(f, t[:, 1], f2)
        scatter(f, t[:, 2], f3)
        scatter(f, t[:, 0], -f2 - f3)
        W = 0.5 * (I1 - 3) + self.c * (I1 - 3) ** 3
        return f, float(np.sum(self.A0 * W))

    def bending(self, x):
        e = self.edges
        x1, x2, x3, x4 = (x[e[:, i]] for i in range(4))
        x21, x31, x34, x24 = x2 - x1, x3 - x1, x3 - x4, x2 - x4
        xi = np.cross(x21, x31)
        ze = np.cross(x34, x24)
        nxi = np.linalg.norm(xi, axis=1)
        nze = np.linalg.norm(ze, axis=1)
        cos = np.clip(np.einsum("ij,ij->i", xi, ze) / (nxi * nze), -1, 1)
        beta = self.kb
        b11 = (-beta * cos / nxi**2)[:, None]
        b12 = (beta / (nxi * nze))[:, None]
        b22 = (-beta * cos / nze**2)[:, None]
        x32, x13, x42, x23 = x3 - x2, x1 - x3, x4 - x2, x2 - x3
        cr = np.cross
        f1 = b11 * cr(xi, x32) + b12 * cr(ze, x32)
        f2 = b11 * cr(xi, x13) + b12 * (cr(xi, x34) + cr(ze, x13)) + b22 * cr(ze, x34)
        f3 = b11 * cr(xi, x21) + b12 * (cr(xi, x42) + cr(ze, x21)) + b22 * cr(ze, x42)
        f4 = b12 * cr(xi, x23) + b22 * cr(ze, x23)
        f = np.zeros_like(x)
        for i, fi in enumerate((f1, f2, f3, f4)):
            scatter(f, e[:, i], fi)
        return f, float(np.sum(self.kb * (1 - cos)))

    def force(self, x):
        fm, _ = self.membrane(x)
        fb, _ = self.bending(x)
        return (fm + fb) / self.ca

    def velocity(self, x):
        return self.vinf(x) + mobility_apply(x, self.force(x), self.k)


def mobility_apply(x, F, k):
    """Fast sum_j G_k(x_i - x_j) F_j (same result as stokeslet.velocity(x, x, F, k))."""
    dx = x[:, None, 0] - x[None, :, 0]
    dy = x[:, None, 1] - x[None, :, 1]
    dz = x[:, None, 2] - x[None, :, 2]
    r2 = dx * dx + dy * dy + dz * dz
    near = r2 < (6.0 / k) ** 2
    r = np.sqrt(r2)
    with np.errstate(divide="ignore"):
        inv = np.where(r > 0, 1.0 / r, 0.0)
    A = inv / (8 * np.pi)
    B = A * inv * inv
    rn = r[near]
    An, Bn = stokeslet.coeffs(rn, k)
    A[near] = An
    B[near] = Bn
    w = B * (dx * F[None, :, 0] + dy * F[None, :, 1] + dz * F[None, :, 2])
    out = A @ F
    out[:, 0] += np.einsum("ij,ij->i", w, dx)
    out[:, 1] += np.einsum("ij,ij->i", w, dy)
    out[:, 2] += np.einsum("ij,ij->i", w, dz)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rings", type=int, default=10)
    ap.add_argument("--flow", default="planar")
    ap.add_argument("--ca", type=float, default=0.32)
    ap.add_argument("--c", type=float, default=0.0)
    ap.add_argument("--tmax", type=float, default=10.0)
    ap.add_argument("--dt", type=float, default=0.0, help="0: min(0.1 Ca l_min, 5e-4); <0: 0.1 Ca l_min uncapped")
    ap.add_argument("--every", type=float, default=0.1)
    ap.add_argument("--init", default="", help=".npy of initial positions")
    ap.add_argument("--save", default="", help=".npy of final positions")
    ap.add_argument("--perturb", type=float, default=1e-4, help="random z perturbation amplitude")
    ap.add_argument("--out", default="minisim.csv")
    a = ap.parse_args()
    x0, t = disc_mesh(a.rings)
    sh = Sheet(x0, t, a.ca, a.c, flow=a.flow)
    x = np.load(a.init) if a.init else x0.copy()
    rng = np.random.default_rng(0)
    x = x + a.perturb * rng.normal(size=x.shape) * np.array([0, 0, 1])
    dt = 0.1 * a.ca * sh.lmin
    if a.dt == 0:
        dt = min(dt, 5e-4)
    elif a.dt > 0:
        dt = a.dt
    nsteps = int(np.ceil(a.tmax / dt))
    every = max(1, int(round(a.every / dt)))
    t0 = time.time()
    with open(a.out, "w") as f:
        f.write("t,l,width,zdev,Es,maxspeed,wall\n")
        for n in range(nsteps + 1):
            if n % every == 0 or n == nsteps:
                v = sh.velocity(x)
                _, Es = sh.membrane(x)
                f.write(f"{n * dt:.5f},{x[:, 0].max() - x[:, 0].min():.6f},{x[:, 1].max() - x[:, 1].min():.6f},"
                        f"{np.abs(x[:, 2] - x[:, 2].mean()).max():.3e},{Es:.6e},{np.abs(v).max():.3e},{time.time() - t0:.1f}\n")
                f.flush()
                if x[:, 0].max() - x[:, 0].min() > 40:
                    break
            if n == nsteps:
                break
            k1 = sh.velocity(x)
            k2 = sh.velocity(x + 0.5 * dt * k1)
            k3 = sh.velocity(x + 0.5 * dt * k2)
            k4 = sh.velocity(x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if a.save:
        np.save(a.save, x)
    print(f"done {n} steps dt={dt:.2e} wall {time.time() - t0:.1f}s; l={x[:, 0].max() - x[:, 0].min():.4f}")


if __name__ == "__main__":
    main()
