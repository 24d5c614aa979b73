"""Observed order of convergence from three meshes, for the mesh-convergence post-processing
scripts (standard library only, unlike post.py).

For values q1, q2, q3 on meshes of spacing h1 > h2 > h3 the observed order p solves
(q1 - q2) / (q2 - q3) = (h1^p - h2^p) / (h2^p - h3^p) (for a constant refinement ratio r this is
log(|q1 - q2| / |q2 - q3|) / log r); Richardson then gives q3 + (q3 - q2) / ((h2/h3)^p - 1)."""


def observed_order(h, q, lo=1e-3, hi=12.0):
    """p in [lo, hi] by bisection; None when the differences change sign (or one is zero), or
    when no p in [lo, hi] fits (the differences grow faster than any order in the range allows)."""
    d12, d23 = q[0] - q[1], q[1] - q[2]
    if d12 == 0 or d23 == 0 or (d12 > 0) != (d23 > 0):
        return None
    ratio = d12 / d23

    def f(p):
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - ratio

    if f(lo) * f(hi) > 0:
        return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(lo) * f(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)
