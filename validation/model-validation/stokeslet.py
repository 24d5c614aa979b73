"""Independent numpy implementation of the paper's regularized Stokeslet (eta = 1) and of the
paper's disc mesh nodes, for post-processing and for the rigid-limit cross-check.

G_k(x) = erf(k r)/(8 pi r) (I + x x^T/r^2) + k exp(-k^2 r^2)/(4 pi^1.5) (I - x x^T/r^2)
       = A(r) I + B(r) x x^T,
A = erf(kr)/(8 pi r) + k e/(4 pi^1.5),   B = [erf(kr)/(8 pi r) - k e/(4 pi^1.5)] / r^2,
with the small-kr series (no 0/0):  A -> k/(4 pi^1.5) (2 - 4 (kr)^2/3 + (kr)^4 (1/10 + 1/2) ...),
B -> k^3/(6 pi^1.5) (1 - 3 (kr)^2/5 ...).  G_k(0) = k/(2 pi^1.5) I.
"""
import numpy as np
from scipy.special import erf

PI15 = np.pi**1.5


def coeffs(r, k):
    r = np.asarray(r, float)
    kr = k * r
    small = kr < 1e-2
    rs = np.where(small, 1.0, r)
    e = np.exp(-(kr**2))
    er = erf(k * rs) / (8 * np.pi * rs)
    ke = k * e / (4 * PI15)
    A = er + ke
    B = (er - ke) / rs**2
    # series: erf(kr)/(8 pi r) = k/(4 pi^1.5) (1 - t/3 + t^2/10 - t^3/42),  t = (kr)^2
    #         k e/(4 pi^1.5)   = k/(4 pi^1.5) (1 - t + t^2/2 - t^3/6)
    t = kr**2
    c = k / (4 * PI15)
    A_s = c * (2 - 4 * t / 3 + 0.6 * t**2 - (1 / 42 + 1 / 6) * t**3)
    B_s = c * k**2 * (2 / 3 - 0.4 * t + (1 / 6 - 1 / 42) * t**2)
    return np.where(small, A_s, A), np.where(small, B_s, B)


def velocity(targets, sources, forces, k, chunk=2000):
    """u(t) = sum_j G_k(t - x_j) F_j."""
    targets = np.atleast_2d(targets)
    out = np.zeros_like(targets, dtype=float)
    for s in range(0, len(targets), chunk):
        t = targets[s:s + chunk]
        d = t[:, None, :] - sources[None, :, :]
        r = np.linalg.norm(d, axis=-1)
        A, B = coeffs(r, k)
        dF = np.einsum("ijk,jk->ij", d, forces)
        out[s:s + chunk] = A @ forces + np.einsum("ij,ijk->ik", B * dF, d)
    return out


def mobility_matrix(x, k):
    """Dense 3N x 3N matrix [G_k(x_i - x_j)] (node-major: row 3 i + a)."""
    n = len(x)
    d = x[:, None, :] - x[None, :, :]
    r = np.linalg.norm(d, axis=-1)
    A, B = coeffs(r, k)
    M = B[:, :, None, None] * d[:, :, :, None] * d[:, :, None, :]
    del d
    idx = np.arange(3)
    M[:, :, idx, idx] += A[:, :, None]
    return M.transpose(0, 2, 1, 3).reshape(3 * n, 3 * n)


def disc_nodes(rings):
    """The paper's disc: a centre node and ring i = 1..rings at radius i/rings with 4 i nodes
    (rings = 20: 841 nodes, 80 on the rim, 1600 triangles, l_min = 0.05)."""
    pts = [np.zeros(3)]
    for i in range(1, rings + 1):
        m = 4 * i
        th = 2 * np.pi * np.arange(m) / m
        rr = i / rings
        pts.append(np.stack([rr * np.cos(th), rr * np.sin(th), np.zeros(m)], axis=-1))
    return np.vstack([p.reshape(-1, 3) for p in pts])


def min_distance(x):
    from scipy.spatial import cKDTree
    d, _ = cKDTree(x).query(x, k=2)
    return d[:, 1].min()


def self_check():
    k = 3.0
    # continuity of the series switch
    for r0 in (1e-2 / k,):
        a1, b1 = coeffs(np.array([r0 * (1 - 1e-9)]), k)
        a2, b2 = coeffs(np.array([r0 * (1 + 1e-9)]), k)
        assert abs(a1 - a2) / abs(a1) < 1e-10 and abs(b1 - b2) / abs(b1) < 1e-8, (a1, a2, b1, b2)
    A0, B0 = coeffs(np.array([0.0]), k)
    assert abs(A0[0] - k / (2 * PI15)) < 1e-15
    # far: Oseen
    r = 10.0 / k
    A, B = coeffs(np.array([r]), k)
    assert abs(A[0] - 1 / (8 * np.pi * r)) < 1e-16 and abs(B[0] - 1 / (8 * np.pi * r**3)) < 1e-16
    # SPD mobility matrix
    x = disc_nodes(6)
    M = mobility_matrix(x, 2.1842 * 6)
    np.linalg.cholesky(M)
    assert np.allclose(M, M.T, atol=1e-14)
    # velocity() equals the matrix product
    rng = np.random.default_rng(0)
    F = rng.normal(size=x.shape)
    assert np.allclose(velocity(x, x, F, 2.1842 * 6), (M @ F.ravel()).reshape(-1, 3), atol=1e-13)
    n = disc_nodes(20)
    assert len(n) == 841 and abs(min_distance(n) - 0.05) < 1e-12
    print("stokeslet.py: checks passed")


if __name__ == "__main__":
    self_check()
