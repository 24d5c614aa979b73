"""lamina.evaluate and lamina.Operator: against a numpy direct sum, k right-hand sides, bad input."""

import math

import numpy as np
import pytest

import lamina

KAPPA = 12.0
ALPHA = 3.0


def rng_points(n, seed=1):
    r = np.random.default_rng(seed)
    return r.uniform(-1, 1, (n, 3)), r.standard_normal((n, 3))


def numpy_kernel(kind, d):
    """The 3x3 tensor G(d) of lamina_kernels (viscosity 1) for displacements d (K, 3), d != 0."""
    r = np.linalg.norm(d, axis=1)
    rr = np.einsum("ki,kj->kij", d, d) / r[:, None, None] ** 2
    eye = np.eye(3)[None]
    if kind == "oseen":
        return (eye + rr) / (8 * math.pi * r[:, None, None])
    if kind == "regularized":
        k = KAPPA
        erf = np.array([math.erf(k * x) for x in r])
        a = erf / (8 * math.pi * r)
        b = k * np.exp(-(k**2) * r**2) / (4 * math.pi**1.5)
        return a[:, None, None] * (eye + rr) + b[:, None, None] * (eye - rr)
    if kind == "brinkman":
        R = ALPHA * r
        e = np.exp(-R)
        c = 2 / (8 * math.pi * ALPHA**2 * r**3)
        p = 2 * (1 - (1 + R) * e)
        q = (1 + R + R**2) * e - 1
        return c[:, None, None] * (p[:, None, None] * rr + q[:, None, None] * (eye - rr))
    raise ValueError(kind)


def numpy_sum(kind, x, f, t=None):
    """u_i = sum_j G(t_i - x_j) f_j, with the self term kappa / (2 pi^1.5) I for a target on a
    source (none for Oseen)."""
    tt = x if t is None else t
    u = np.zeros((len(tt), 3))
    for i, p in enumerate(tt):
        d = p[None, :] - x
        on = np.all(d == 0, axis=1)
        g = numpy_kernel(kind, d[~on])
        u[i] = np.einsum("kij,kj->i", g, f[~on])
        if on.any() and kind != "oseen":
            u[i] += KAPPA / (2 * math.pi**1.5) * f[on].sum(axis=0)
    return u


def params(kind):
    return {"oseen": {}, "regularized": {"kappa": KAPPA}, "brinkman": {"alpha": ALPHA, "kappa": KAPPA}}[kind]


@pytest.mark.parametrize("kind", ["oseen", "regularized", "brinkman"])
def test_direct_matches_numpy(kind):
    x, f = rng_points(150)
    u = lamina.evaluate(x, f, kernel=kind, backend="direct", **params(kind))
    ref = numpy_sum(kind, x, f)
    assert u.shape == (150, 3) and u.dtype == np.float64
    np.testing.assert_allclose(u, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("kind", ["oseen", "regularized", "brinkman"])
def test_targets_match_numpy(kind):
    x, f = rng_points(120)
    t, _ = rng_points(40, seed=7)
    t[3] = x[5]  # a target on a source: the self term (Brinkman: its kappa)
    u = lamina.evaluate(x, f, kernel=kind, targets=t, backend="direct", **params(kind))
    ref = numpy_sum(kind, x, f, t)
    assert u.shape == (40, 3)
    np.testing.assert_allclose(u, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("kind", ["oseen", "regularized"])
def test_fmm_within_tolerance(kind):
    x, f = rng_points(6000, seed=3)
    exact = lamina.evaluate(x, f, kernel=kind, backend="direct", **params(kind))
    u = lamina.evaluate(x, f, kernel=kind, backend="fmm", tol=1e-6, **params(kind))
    err = np.linalg.norm(u - exact) / np.linalg.norm(exact)
    assert 0 < err < 1e-6


def test_auto_is_direct_for_small_sets():
    x, f = rng_points(300)
    a = lamina.evaluate(x, f, kappa=KAPPA)
    d = lamina.evaluate(x, f, kappa=KAPPA, backend="direct")
    assert np.array_equal(a, d)


def test_threads_do_not_change_results():
    x, f = rng_points(3000, seed=4)
    for backend in ["direct", "fmm"]:
        one = lamina.evaluate(x, f, kappa=KAPPA, backend=backend, threads=1)
        two = lamina.evaluate(x, f, kappa=KAPPA, backend=backend, threads=2)
        assert np.array_equal(one, two), backend


def test_conversions_once():
    """Non-contiguous, float32, Fortran order and lists give the result of the float64 array."""
    x, f = rng_points(100)
    ref = lamina.evaluate(x, f, kappa=KAPPA)
    big = np.zeros((100, 6))
    big[:, ::2] = f
    assert np.array_equal(lamina.evaluate(x, big[:, ::2], kappa=KAPPA), ref)
    assert np.array_equal(lamina.evaluate(np.asfortranarray(x), f, kappa=KAPPA), ref)
    assert np.array_equal(lamina.evaluate(x.tolist(), f.tolist(), kappa=KAPPA), ref)
    x32 = x.astype(np.float32)
    assert np.array_equal(lamina.evaluate(x32, f, kappa=KAPPA), lamina.evaluate(x32.astype(np.float64), f, kappa=KAPPA))
    # the inputs are not written to
    x0 = x.copy()
    lamina.evaluate(x, f, kappa=KAPPA)
    assert np.array_equal(x, x0)


def test_read_only_input_accepted():
    x, f = rng_points(50)
    ref = lamina.evaluate(x, f, kappa=KAPPA)
    x.setflags(write=False)
    assert np.array_equal(lamina.evaluate(x, f, kappa=KAPPA), ref)


@pytest.mark.parametrize("backend", ["direct", "fmm"])
def test_operator_k_rhs_equals_single_calls(backend):
    x, _ = rng_points(2500, seed=5)
    fs = np.random.default_rng(9).standard_normal((4, 2500, 3))
    op = lamina.Operator(x, kappa=KAPPA, backend=backend, tol=1e-6)
    many = op.apply(fs)
    assert many.shape == (4, 2500, 3)
    for k in range(4):
        assert np.array_equal(many[k], op.apply(fs[k])), k
    # the bound operator is evaluate's map, bit for bit
    assert np.array_equal(op.apply(fs[0]), lamina.evaluate(x, fs[0], kappa=KAPPA, backend=backend, tol=1e-6))
    if backend == "fmm":
        s = op.stats
        assert s["order"] > 0 and s["leaf_size"] > 0 and s["t_total"] > 0
    else:
        assert op.stats is None


def test_operator_with_targets():
    x, f = rng_points(200)
    t, _ = rng_points(30, seed=11)
    op = lamina.Operator(x, kappa=KAPPA, targets=t)
    assert op.n_sources == 200 and op.n_targets == 30 and op.shape == (90, 600)
    ref = lamina.evaluate(x, f, kappa=KAPPA, targets=t)
    assert np.array_equal(op.apply(f), ref)
    two = op.apply(np.stack([f, 2 * f]))
    assert np.array_equal(two[0], ref) and np.array_equal(two[1], op.apply(2 * f))


def test_operator_empty_batch():
    x, f = rng_points(20)
    op = lamina.Operator(x, kappa=KAPPA)
    assert op.apply(np.zeros((0, 20, 3))).shape == (0, 20, 3)


BAD = [
    (dict(points=np.zeros((5, 2))), "points must have shape"),
    (dict(points=np.zeros(15)), "points must have shape"),
    (dict(forces=np.zeros((4, 3))), "points has 5 rows but forces has 4"),
    (dict(points=np.array([[0, 0, 0]] * 4 + [[np.nan, 0, 0]], float)), "points row 4 is not finite"),
    (dict(forces=np.array([[0, 0, 0]] * 2 + [[0, np.inf, 0]] * 3, float)), "forces row 2 is not finite"),
    (dict(targets=np.array([[np.nan, 0, 0]])), "targets row 0 is not finite"),
    (dict(targets=np.zeros((2, 4))), "targets must have shape"),
    (dict(kernel="stokes"), "unknown kernel"),
    (dict(backend="gpu"), "unknown backend"),
    (dict(kappa=None), "needs kappa"),
    (dict(kappa=-1.0), "kappa must be finite and > 0"),
    (dict(kappa=float("nan")), "kappa must be finite and > 0"),
    (dict(kernel="brinkman"), "needs alpha"),
    (dict(kernel="brinkman", alpha=1.0, kappa=None), "needs kappa"),
    (dict(tol=0.5), "tol"),
    (dict(tol=1e-12, backend="fmm"), "tol"),
    (dict(points=np.zeros((5, 3), complex)), "is not a real number type"),
    (dict(points=np.array([["a", "b", "c"]] * 5)), "is not a real number type"),
    (dict(points=[[0, 0], [1]]), "points"),
    (dict(threads=0), "threads must be at least 1"),
]


@pytest.mark.parametrize("bad,message", BAD)
def test_bad_input(bad, message):
    args = dict(points=np.random.default_rng(0).uniform(size=(5, 3)), forces=np.ones((5, 3)), kappa=KAPPA)
    args.update(bad)
    p, f = args.pop("points"), args.pop("forces")
    with pytest.raises(ValueError, match=message):
        lamina.evaluate(p, f, **args)


def test_brinkman_target_on_source_needs_kappa():
    x, f = rng_points(10)
    with pytest.raises(ValueError, match="coincides with a source"):
        lamina.evaluate(x, f, kernel="brinkman", alpha=1.0, targets=x[:2])
    # away from the sources kappa is not needed
    u = lamina.evaluate(x, f, kernel="brinkman", alpha=1.0, targets=x[:2] + 0.01)
    assert np.isfinite(u).all()


def test_operator_bad_input():
    x, f = rng_points(10)
    op = lamina.Operator(x, kappa=KAPPA)
    with pytest.raises(ValueError, match="forces has 9 rows but the operator has 10 points"):
        op.apply(f[:9])
    with pytest.raises(ValueError, match=r"forces must have shape \(N, 3\) or \(k, N, 3\)"):
        op.apply(np.zeros((2, 2, 10, 3)))
    bad = f.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="forces row 7 is not finite"):
        op.apply(bad)
    with pytest.raises(ValueError, match="points row 0 is not finite"):
        lamina.Operator(np.full((3, 3), np.inf), kappa=KAPPA)
    with pytest.raises(ValueError, match="unknown kernel"):
        lamina.Operator(x, kernel="x")
    with pytest.raises(TypeError):
        lamina.evaluate(x, f, KAPPA)  # keyword-only options


def test_operator_threads_do_not_change_results():
    x, _ = rng_points(3000, seed=6)
    fs = np.random.default_rng(3).standard_normal((2, 3000, 3))
    a = lamina.Operator(x, kappa=KAPPA, backend="fmm", threads=1).apply(fs)
    b = lamina.Operator(x, kappa=KAPPA, backend="fmm", threads=2).apply(fs)
    assert np.array_equal(a, b)
