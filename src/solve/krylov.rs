//! Restarted, right-preconditioned GMRES (flexible form) and the Arnoldi process, on flat `f64`
//! vectors, matrix-free.
//!
//! GMRES (Saad & Schultz 1986; Saad, *Iterative Methods for Sparse Linear Systems*, 2nd ed.,
//! Alg. 9.5 "FGMRES"): for `A x = b` with a right preconditioner `P ≈ A`, each cycle builds an
//! orthonormal basis `V` of the Krylov space of `A P^-1` by modified Gram–Schmidt (with one
//! re-orthogonalization pass when a vector loses more than half its norm, Daniel–Gragg–Kaufman–
//! Stewart), keeps `Z_j = P^-1 v_j`, reduces the Hessenberg matrix with Givens rotations and stops
//! when the residual estimate `|g_{j+1}|` falls below `max(rtol |b|, atol)`. The update is
//! `x += Z y`, and convergence is declared only on the true residual `|b - A x|` (one more
//! application), since the operators here are linear only to the accuracy of their differences. Keeping `Z` (flexible GMRES) lets the preconditioner change between iterations and
//! costs one preconditioner application per iteration.
//!
//! Every reduction (dot products, norms) runs sequentially in index order, so the iterates are
//! bitwise independent of the thread count; only the operator and the preconditioner run threaded,
//! and those are deterministic themselves.

pub use super::linop::{Identity, Precond};
use crate::model::system::SimError;

/// GMRES met a non-finite update (its only error of its own); an operator's error type takes it
/// in (`From`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("non-finite GMRES update")]
pub struct NonFiniteUpdate;

impl From<NonFiniteUpdate> for SimError {
    fn from(_: NonFiniteUpdate) -> SimError {
        SimError::NonFinite { what: "GMRES update", node: 0 }
    }
}

/// What [`gmres`] applies: `&A` for a [`super::linop::LinOp`] `A`.
pub trait GmresOperator {
    /// The error of an application.
    type Error: From<NonFiniteUpdate>;
    /// The dimension.
    fn dim(&self) -> usize;
    /// `y = A x`.
    fn apply(&mut self, x: &[f64], y: &mut [f64]) -> Result<(), Self::Error>;
}

impl<A: super::linop::LinOp + ?Sized> GmresOperator for &A
where
    A::Error: From<NonFiniteUpdate>,
{
    type Error = A::Error;
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn apply(&mut self, x: &[f64], y: &mut [f64]) -> Result<(), A::Error> {
        (**self).apply(x, y)
    }
}

pub use super::linop::dot;

/// Euclidean norm.
#[inline]
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// `y += a x`.
#[inline]
pub fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// GMRES settings.
#[derive(Clone, Copy, Debug)]
pub struct GmresOpts {
    /// Krylov vectors per cycle.
    pub restart: usize,
    /// Total iterations (operator applications) allowed.
    pub max_iter: usize,
    /// Stop at `|b - A x| <= max(rtol |b|, atol)`.
    pub rtol: f64,
    pub atol: f64,
}

impl Default for GmresOpts {
    fn default() -> Self {
        GmresOpts { restart: 60, max_iter: 600, rtol: 1e-6, atol: 0.0 }
    }
}

/// What a GMRES solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GmresStats {
    /// Operator applications.
    pub iters: usize,
    /// Whether the tolerance was met.
    pub converged: bool,
    /// Final residual estimate over `|b|`.
    pub rel_res: f64,
}

/// Solve `A x = b` from the initial guess in `x` (restarted flexible GMRES, right-preconditioned).
/// Convergence is confirmed on the true residual (one more application). A restart cycle that
/// cuts the true residual by less than [`STALL_RATIO`] ends the solve unconverged (stagnation).
pub fn gmres<A: GmresOperator>(
    a: A,
    p: &mut dyn Precond,
    b: &[f64],
    x: &mut [f64],
    opts: &GmresOpts,
) -> Result<GmresStats, A::Error> {
    gmres_impl(a, p, b, x, opts, false)
}

/// [`gmres`] for an operator that is linear to round-off (no differences inside): convergence
/// is declared on the Givens residual estimate, which is then exact up to round-off, saving the
/// confirming application.
pub fn gmres_linear<A: GmresOperator>(
    a: A,
    p: &mut dyn Precond,
    b: &[f64],
    x: &mut [f64],
    opts: &GmresOpts,
) -> Result<GmresStats, A::Error> {
    gmres_impl(a, p, b, x, opts, true)
}

/// A restart cycle that leaves the true residual above this fraction of its value at the cycle's
/// start ends the solve, unconverged (stagnation; see [`gmres`]).
pub const STALL_RATIO: f64 = 0.9;

fn gmres_impl<A: GmresOperator>(
    mut a: A,
    p: &mut dyn Precond,
    b: &[f64],
    x: &mut [f64],
    opts: &GmresOpts,
    trust_estimate: bool,
) -> Result<GmresStats, A::Error> {
    let n = a.dim();
    assert_eq!(b.len(), n);
    assert_eq!(x.len(), n);
    let bnorm = norm(b);
    let mut st = GmresStats { iters: 0, converged: false, rel_res: 1.0 };
    if bnorm == 0.0 {
        x.iter_mut().for_each(|v| *v = 0.0);
        st.converged = true;
        st.rel_res = 0.0;
        return Ok(st);
    }
    let target = (opts.rtol * bnorm).max(opts.atol);
    let m = opts.restart.max(1);
    let mut r = vec![0.0; n];
    let mut w = vec![0.0; n];
    let mut v: Vec<Vec<f64>> = Vec::with_capacity(m + 1);
    let mut z: Vec<Vec<f64>> = Vec::with_capacity(m);
    let mut first = true;
    let mut prev_beta: Option<f64> = None;
    loop {
        // r = b - A x (no application for a zero initial guess: A 0 = 0)
        if first && x.iter().all(|v| *v == 0.0) {
            r.copy_from_slice(b);
        } else {
            a.apply(x, &mut r)?;
            for i in 0..n {
                r[i] = b[i] - r[i];
            }
        }
        first = false;
        let beta = norm(&r);
        st.rel_res = beta / bnorm;
        if beta <= target {
            st.converged = true;
            return Ok(st);
        }
        if st.iters >= opts.max_iter {
            return Ok(st);
        }
        // stagnation: a whole cycle that cut the true residual by less than STALL_RATIO. With a
        // Jacobian product linear only to ~1e-8 (a one-sided difference) the residual cannot go
        // much below that, and further cycles only spend applications (they did: tangent solves
        // ran to their 800-iteration cap, validation/newton/README.md)
        if let Some(pb) = prev_beta {
            if beta > STALL_RATIO * pb {
                return Ok(st);
            }
        }
        prev_beta = Some(beta);
        v.clear();
        z.clear();
        v.push(r.iter().map(|ri| ri / beta).collect());
        let mut h = vec![vec![0.0; m]; m + 1]; // h[i][j]
        let mut cs = vec![0.0; m];
        let mut sn = vec![0.0; m];
        let mut g = vec![0.0; m + 1];
        g[0] = beta;
        let mut k = 0;
        while k < m && st.iters < opts.max_iter {
            let mut zk = vec![0.0; n];
            p.apply(&v[k], &mut zk);
            a.apply(&zk, &mut w)?;
            st.iters += 1;
            z.push(zk);
            let w0 = norm(&w);
            for i in 0..=k {
                let hik = dot(&w, &v[i]);
                h[i][k] = hik;
                axpy(-hik, &v[i], &mut w);
            }
            let mut hn = norm(&w);
            if hn < 0.5 * w0 {
                // re-orthogonalize once
                for i in 0..=k {
                    let c = dot(&w, &v[i]);
                    h[i][k] += c;
                    axpy(-c, &v[i], &mut w);
                }
                hn = norm(&w);
            }
            h[k + 1][k] = hn;
            // apply the previous rotations to the new column
            for i in 0..k {
                let t = cs[i] * h[i][k] + sn[i] * h[i + 1][k];
                h[i + 1][k] = -sn[i] * h[i][k] + cs[i] * h[i + 1][k];
                h[i][k] = t;
            }
            let (c, s) = givens(h[k][k], h[k + 1][k]);
            cs[k] = c;
            sn[k] = s;
            h[k][k] = c * h[k][k] + s * h[k + 1][k];
            h[k + 1][k] = 0.0;
            g[k + 1] = -s * g[k];
            g[k] *= c;
            k += 1;
            let res = g[k].abs();
            st.rel_res = res / bnorm;
            if res <= target || hn == 0.0 || !hn.is_finite() {
                break;
            }
            v.push(w.iter().map(|wi| wi / hn).collect());
        }
        // y = H^-1 g (upper triangular k x k), x += Z y
        let mut y = vec![0.0; k];
        for i in (0..k).rev() {
            let mut s = g[i];
            for j in i + 1..k {
                s -= h[i][j] * y[j];
            }
            y[i] = if h[i][i] != 0.0 { s / h[i][i] } else { 0.0 };
        }
        for (j, yj) in y.iter().enumerate() {
            axpy(*yj, &z[j], x);
        }
        if !y.iter().all(|v| v.is_finite()) {
            return Err(NonFiniteUpdate.into());
        }
        if trust_estimate && st.rel_res * bnorm <= target {
            st.converged = true;
            return Ok(st);
        }
        // the next pass computes the true residual: the estimate is exact only for an exactly
        // linear operator, and a Jacobian product by differences is linear only to ~1e-8
        if st.iters >= opts.max_iter {
            // true residual of the final iterate
            a.apply(x, &mut r)?;
            for i in 0..n {
                r[i] = b[i] - r[i];
            }
            st.rel_res = norm(&r) / bnorm;
            st.converged = st.rel_res * bnorm <= target;
            return Ok(st);
        }
    }
}

/// A Givens rotation `(c, s)` with `[c s; -s c] [a; b] = [r; 0]`.
#[inline]
fn givens(a: f64, b: f64) -> (f64, f64) {
    if b == 0.0 {
        (1.0, 0.0)
    } else if a == 0.0 {
        (0.0, 1.0)
    } else {
        let r = a.hypot(b);
        (a / r, b / r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::linop::LinOp;
    use std::cell::Cell;

    /// A nonsymmetric tridiagonal test matrix.
    struct Tri {
        n: usize,
    }
    impl LinOp for Tri {
        type Error = SimError;
        fn dim(&self) -> usize {
            self.n
        }
        fn apply(&self, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
            for i in 0..self.n {
                let mut s = (2.0 + i as f64 * 0.01) * x[i];
                if i > 0 {
                    s -= 1.3 * x[i - 1];
                }
                if i + 1 < self.n {
                    s -= 0.7 * x[i + 1];
                }
                y[i] = s;
            }
            Ok(())
        }
    }
    /// Jacobi preconditioner of `Tri`.
    struct Jac;
    impl Precond for Jac {
        fn apply(&mut self, r: &[f64], z: &mut [f64]) {
            for i in 0..r.len() {
                z[i] = r[i] / (2.0 + i as f64 * 0.01);
            }
        }
    }

    #[test]
    fn gmres_solves_a_nonsymmetric_system_with_restarts() {
        let n = 200;
        let b: Vec<f64> = (0..n).map(|i| ((i * 7) % 13) as f64 - 6.0).collect();
        for restart in [10, 200] {
            let mut x = vec![0.0; n];
            let opts = GmresOpts { restart, max_iter: 2000, rtol: 1e-12, atol: 0.0 };
            let st = gmres(&Tri { n }, &mut Jac, &b, &mut x, &opts).unwrap();
            assert!(st.converged, "restart {restart}: {st:?}");
            let mut ax = vec![0.0; n];
            Tri { n }.apply(&x, &mut ax).unwrap();
            let err: f64 = ax.iter().zip(&b).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
            assert!(err <= 1e-11 * norm(&b), "restart {restart}: true residual {err}");
        }
        // the preconditioner must help: fewer iterations with it
        let mut x = vec![0.0; n];
        let opts = GmresOpts { restart: 200, max_iter: 2000, rtol: 1e-10, atol: 0.0 };
        let with = gmres(&Tri { n }, &mut Jac, &b, &mut x, &opts).unwrap().iters;
        let mut x = vec![0.0; n];
        let without = gmres(&Tri { n }, &mut Identity, &b, &mut x, &opts).unwrap().iters;
        assert!(with <= without, "{with} vs {without}");
    }

    /// `Tri` plus a perturbation of relative size 1e-8 that jumps with the last bits of `x` (as
    /// the round-off of a Jacobian product by a difference does): no iteration gets below it.
    struct Noisy {
        n: usize,
        applications: Cell<usize>,
    }
    impl LinOp for Noisy {
        type Error = SimError;
        fn dim(&self) -> usize {
            self.n
        }
        fn apply(&self, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
            self.applications.set(self.applications.get() + 1);
            Tri { n: self.n }.apply(x, y)?;
            let bits = x.iter().fold(0u64, |h, v| h.rotate_left(5) ^ v.to_bits());
            let u = (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
            y[0] += 1e-8 * norm(x) * (2.0 * u - 1.0);
            Ok(())
        }
    }

    #[test]
    fn gmres_stops_on_stagnation() {
        let n = 200;
        let b: Vec<f64> = (0..n).map(|i| ((i * 7) % 13) as f64 - 6.0).collect();
        let opts = GmresOpts { restart: 20, max_iter: 2000, rtol: 1e-14, atol: 0.0 };
        let mut x = vec![0.0; n];
        let a = Noisy { n, applications: Cell::new(0) };
        let st = gmres(&a, &mut Jac, &b, &mut x, &opts).unwrap();
        assert!(!st.converged, "{st:?}");
        // it got as far as the perturbation allows, then stopped long before the cap
        assert!(st.rel_res < 1e-7, "{st:?}");
        assert!(st.iters <= opts.max_iter / 4, "{st:?}: ran on after stagnating");
        // the same system without the perturbation converges to 1e-14
        let mut x = vec![0.0; n];
        let st = gmres(&Tri { n }, &mut Jac, &b, &mut x, &opts).unwrap();
        assert!(st.converged, "{st:?}");
    }

    #[test]
    fn gmres_reports_non_convergence() {
        let n = 100;
        let b = vec![1.0; n];
        let mut x = vec![0.0; n];
        let opts = GmresOpts { restart: 3, max_iter: 5, rtol: 1e-14, atol: 0.0 };
        let st = gmres(&Tri { n }, &mut Identity, &b, &mut x, &opts).unwrap();
        assert!(!st.converged);
        assert!(st.iters <= 5);
    }

    /// Counts applications.
    struct Counted(Tri, Cell<usize>);
    impl LinOp for Counted {
        type Error = SimError;
        fn dim(&self) -> usize {
            self.0.n
        }
        fn apply(&self, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
            self.1.set(self.1.get() + 1);
            self.0.apply(x, y)
        }
    }

    /// `gmres_linear` trusts the residual estimate: it meets the tolerance on the true residual
    /// of a linear operator and saves the confirming application; a zero start costs none.
    #[test]
    fn gmres_linear_saves_applications() {
        let n = 200;
        let b: Vec<f64> = (0..n).map(|i| ((i * 5) % 11) as f64 - 5.0).collect();
        let opts = GmresOpts { restart: 200, max_iter: 2000, rtol: 1e-10, atol: 0.0 };
        let a1 = Counted(Tri { n }, Cell::new(0));
        let mut x1 = vec![0.0; n];
        let s1 = gmres(&a1, &mut Jac, &b, &mut x1, &opts).unwrap();
        let a2 = Counted(Tri { n }, Cell::new(0));
        let mut x2 = vec![0.0; n];
        let s2 = gmres_linear(&a2, &mut Jac, &b, &mut x2, &opts).unwrap();
        assert!(s1.converged && s2.converged);
        assert_eq!(a1.1.get(), s1.iters + 1, "gmres: iterations plus one confirming application");
        assert_eq!(a2.1.get(), s2.iters, "gmres_linear: iterations only");
        let mut ax = vec![0.0; n];
        Tri { n }.apply(&x2, &mut ax).unwrap();
        let err: f64 = ax.iter().zip(&b).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        assert!(err <= 1.01e-10 * norm(&b), "true residual {err}");
    }
}
