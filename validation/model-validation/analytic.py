"""Analytic perturbation flow of a rigid disc (radius m = 1, plane z = 0) in biaxial extension
v_inf = [x/2, y/2, -z] (units: lengths in m, time in 1/epsdot, eta = 1).

Stream function (axisymmetric; u_rho = -(1/rho) dpsi/dz, u_z = (1/rho) dpsi/drho):
    psi_p = (1/pi) rho^2 z g(l),   g(l) = acot(l) - l / (1 + l^2),
with the oblate-spheroidal coordinate l (the paper's lambda) computed in the non-cancelling form
    s = rho^2 + z^2 - 1,  q = sqrt(s^2 + 4 z^2),
    l^2 = (s + q) / 2        for s > 0,
    l^2 = 2 z^2 / (q - s)    for s <= 0.
Derivatives: Q = l rho^2 / (1 + l^2)^2 + z^2 / l^3,  l_rho = rho / ((1 + l^2) Q),  l_z = z / (l^2 Q).
    u_rho,p = -(rho / pi) [g - 2 z l_z / (1 + l^2)^2]
    u_z,p   =  (z / pi)   [2 g - 2 rho l_rho / (1 + l^2)^2]

Run as a script to check it (asserts): no slip on the disc, the axis formula, the far-field
stresslet limits, and that psi_p derivatives match the closed-form velocities (finite differences).
"""
import numpy as np


def lam(rho, z):
    """Oblate spheroidal coordinate lambda >= 0 (m = 1), cancellation-free."""
    rho = np.asarray(rho, float)
    z = np.asarray(z, float)
    s = rho**2 + z**2 - 1.0
    q = np.sqrt(s**2 + 4.0 * z**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        l2 = np.where(s > 0, 0.5 * (s + q), 2.0 * z**2 / (q - s))
    l2 = np.where(np.isfinite(l2), l2, 0.0)
    return np.sqrt(l2)


def g(l):
    """g(l) = acot(l) - l/(1+l^2), l >= 0.  For l > 4 the two terms cancel to 2/(3 l^3);
    there use the series in u = 1/l: sum_k (-1)^(k+1) 2k/(2k+1) u^(2k+1) (u < 1/4, 24 terms)."""
    l = np.asarray(l, float)
    direct = np.pi / 2 - np.arctan(l) - l / (1.0 + l**2)
    with np.errstate(divide="ignore"):
        u = np.where(l > 4.0, 1.0 / np.maximum(l, 4.0), 0.0)
    ser = np.zeros_like(u)
    for k in range(24, 0, -1):
        ser = ser + (-1) ** (k + 1) * 2 * k / (2 * k + 1) * u ** (2 * k + 1)
    return np.where(l > 4.0, ser, direct)


def psi_p(rho, z):
    return rho**2 * z * g(lam(rho, z)) / np.pi


def u_pert_cyl(rho, z):
    """(u_rho, u_z) of the perturbation, for |z| > 0 or rho > 1 (on the disc itself l = 0 and
    the formula reduces to minus v_inf, handled below)."""
    rho = np.asarray(rho, float)
    z = np.asarray(z, float)
    l = lam(rho, z)
    gl = g(l)
    with np.errstate(divide="ignore", invalid="ignore"):
        Q = l * rho**2 / (1 + l**2) ** 2 + z**2 / l**3
        l_rho = rho / ((1 + l**2) * Q)
        l_z = z / (l**2 * Q)
        zlz = z * l_z
        rlr = rho * l_rho
    # On the disc (z = 0, rho < 1): l = 0, g = pi/2; z*l_z -> 0 and rho*l_rho -> 0 in the limit.
    zlz = np.where(np.isfinite(zlz), zlz, 0.0)
    rlr = np.where(np.isfinite(rlr), rlr, 0.0)
    u_rho = -(rho / np.pi) * (gl - 2 * zlz / (1 + l**2) ** 2)
    u_z = (z / np.pi) * (2 * gl - 2 * rlr / (1 + l**2) ** 2)
    return u_rho, u_z


def u_pert(x):
    """Cartesian perturbation velocity at points x (..., 3)."""
    x = np.asarray(x, float)
    rho = np.hypot(x[..., 0], x[..., 1])
    z = x[..., 2]
    ur, uz = u_pert_cyl(rho, z)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(rho > 0, x[..., 0] / rho, 0.0)
        s = np.where(rho > 0, x[..., 1] / rho, 0.0)
    return np.stack([ur * c, ur * s, uz], axis=-1)


def v_inf(x):
    x = np.asarray(x, float)
    return np.stack([0.5 * x[..., 0], 0.5 * x[..., 1], -x[..., 2]], axis=-1)


def line_points(r):
    """Points at distance r from the origin along [1, 1, 100]."""
    d = np.array([1.0, 1.0, 100.0])
    d /= np.linalg.norm(d)
    return np.outer(np.asarray(r, float), d)


def self_check(verbose=True):
    # 1. no slip on the disc: u_p = -v_inf for z -> 0+, rho < 1
    rho = np.linspace(0.0, 0.999, 200)
    for z in (0.0, 1e-10):
        ur, uz = u_pert_cyl(rho, np.full_like(rho, z))
        err = max(np.max(np.abs(ur + 0.5 * rho)), np.max(np.abs(uz - z)))
        assert err < 1e-8, ("no slip", z, err)
    # total velocity on the disc from the Cartesian form
    xs = np.stack([rho * np.cos(0.3), rho * np.sin(0.3), np.full_like(rho, 1e-12)], axis=-1)
    e_ns = np.max(np.abs(u_pert(xs) + v_inf(xs)))
    assert e_ns < 1e-9, e_ns
    # 1b. the large-l series of g matches the direct form at the switch (l = 4)
    for lv in (3.999999, 4.000001, 6.0):
        d = np.pi / 2 - np.arctan(lv) - lv / (1 + lv**2)
        u = 1 / lv
        ser = sum((-1) ** (k + 1) * 2 * k / (2 * k + 1) * u ** (2 * k + 1) for k in range(1, 40))
        assert abs(g(np.array(lv)) - d) / d < 1e-12 and abs(ser - d) / d < 1e-12, lv
    # 2. axis formula u_z,p(0,0,Z) = (2/pi) Z [acot Z - Z/(1+Z^2)]
    Z = np.logspace(-2, 1.5, 60)  # the reference below cancels for large Z; Z <= 31 keeps 1e-9
    _, uz = u_pert_cyl(np.zeros_like(Z), Z)
    ax = 2 / np.pi * Z * (np.pi / 2 - np.arctan(Z) - Z / (1 + Z**2))
    assert np.max(np.abs(uz - ax) / np.abs(ax)) < 1e-9, np.max(np.abs(uz - ax) / np.abs(ax))
    # 3. far field: u_z,p Z^2 -> 4/(3 pi) on the axis, u_rho,p R^2 -> -2/(3 pi) in the plane
    Zb = 1e4
    _, uz = u_pert_cyl(np.array([0.0]), np.array([Zb]))
    assert abs(uz[0] * Zb**2 - 4 / (3 * np.pi)) < 1e-6, uz[0] * Zb**2
    Rb = 1e4
    ur, _ = u_pert_cyl(np.array([Rb]), np.array([0.0]))
    assert abs(ur[0] * Rb**2 + 2 / (3 * np.pi)) < 1e-6, ur[0] * Rb**2
    # 4. velocities agree with finite differences of psi_p
    rng = np.random.default_rng(1)
    pr = rng.uniform(0.05, 3.0, 50)
    pz = rng.uniform(0.05, 3.0, 50) * rng.choice([-1, 1], 50)
    h = 1e-6
    ur_fd = -(psi_p(pr, pz + h) - psi_p(pr, pz - h)) / (2 * h) / pr
    uz_fd = (psi_p(pr + h, pz) - psi_p(pr - h, pz)) / (2 * h) / pr
    ur, uz = u_pert_cyl(pr, pz)
    e_fd = max(np.max(np.abs(ur - ur_fd)), np.max(np.abs(uz - uz_fd)))
    assert e_fd < 1e-7, e_fd
    # 5. divergence free (cylindrical): (1/rho) d(rho u_rho)/drho + du_z/dz = 0
    div = ((pr + h) * u_pert_cyl(pr + h, pz)[0] - (pr - h) * u_pert_cyl(pr - h, pz)[0]) / (2 * h) / pr \
        + (u_pert_cyl(pr, pz + h)[1] - u_pert_cyl(pr, pz - h)[1]) / (2 * h)
    assert np.max(np.abs(div)) < 1e-6, np.max(np.abs(div))
    # 6. continuity across the plane outside the disc (rho > 1): u_rho even in z, smooth
    ur_p, _ = u_pert_cyl(np.array([1.5]), np.array([1e-9]))
    ur_0, _ = u_pert_cyl(np.array([1.5]), np.array([0.0]))
    assert abs(ur_p[0] - ur_0[0]) < 1e-7
    if verbose:
        print("analytic rigid-disc solution: all checks passed "
              f"(no-slip err {e_ns:.1e}, fd err {e_fd:.1e}, "
              f"Z^2 u_z at Z=1e4: {uz[0] * 0 + u_pert_cyl(np.array([0.0]), np.array([Zb]))[1][0] * Zb**2:.6f} "
              f"vs 4/(3pi) = {4 / (3 * np.pi):.6f})")


if __name__ == "__main__":
    self_check()
