//! Linear operators on flat `f64` vectors, as the Krylov solvers ([`super::krylov`]) see them,
//! and the bordered operator the steady solvers share.
//!
//! * [`LinOp`]: `y = A x`, applied through `&self` (an operator is a fixed linear map; whatever
//!   scratch or counters it keeps live in cells), with its own error type, and to several
//!   right-hand sides at once ([`LinOp::apply_many`]).
//! * [`Precond`] (`z = P^-1 r`) and [`InnerSolve`] (`v <- P^-1 v` in place): the
//!   preconditioners.
//! * [`Bordered`]: an `n x n` operator `A` bordered by `k` columns, rows and a corner,
//!
//!   `[[A, B], [C^T, D]]`,
//!
//!   with `Q` the projection onto the subspace the first `n` unknowns live in ([`Subspace`]: the
//!   sheet's mean-free displacements): `y_x = Q (A Q x + B mu)`, `y_mu = C^T Q x / s + D mu`
//!   (`s` the rows' divisors: the arclength's weight of the shape). Newton's pseudo-transient
//!   step (`[[a I - J, -t], [t^T, 0]]`, [`super::newton`]) and the continuation's corrector and
//!   tangent (`[[-J, -t, -G_p], [t^T, 0, 0], [tau_x^T / N, tau_lam, tau_p]]`,
//!   [`super::continuation`]) are this operator with their own `A` and borders.
//! * [`BorderedPrecond`]: its block preconditioner, by block elimination around an inner solve
//!   `P^-1 ~ A^-1` (Schur complement `S = D - C^T P^-1 B`, `k x k`, inverted exactly).
//!
//! Borders are added from the last to the first (in `B mu` and in `D mu`): the order the solvers
//! summed them in before they shared this operator, so their results did not change.
//!
//! The eigensolver's shift-invert operator (`super::eigs`) is a [`LinOp`] of the same kind
//! (`sigma I - J_c` on the mean-free subspace, no border; it projects its input and output
//! itself), with its preconditioner an [`InnerSolve`] (the sparse LU, then the projection) under
//! a [`BorderedPrecond`] with no border.

use std::cell::RefCell;

/// `sum a_i b_i`, sequential (fixed order).
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    // four partial sums in a fixed pattern: vectorizable and still order-deterministic
    let mut s = [0.0f64; 4];
    let n4 = a.len() / 4 * 4;
    for i in (0..n4).step_by(4) {
        s[0] += a[i] * b[i];
        s[1] += a[i + 1] * b[i + 1];
        s[2] += a[i + 2] * b[i + 2];
        s[3] += a[i + 3] * b[i + 3];
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for i in n4..a.len() {
        t += a[i] * b[i];
    }
    t
}

/// A linear operator `y = A x` on `R^dim` (module docs).
pub trait LinOp {
    /// The error of an application (the sheet's: [`crate::model::system::SimError`]).
    type Error;

    /// The dimension.
    fn dim(&self) -> usize;

    /// `y = A x`.
    fn apply(&self, x: &[f64], y: &mut [f64]) -> Result<(), Self::Error>;

    /// `Y = A X` for the `x.len() / dim` right-hand sides stored one after another in `x`
    /// (column major), into `y` likewise. By default one [`LinOp::apply`] each; an operator
    /// that applies several at once cheaper (the FMM, once per tree) overrides it.
    fn apply_many(&self, x: &[f64], y: &mut [f64]) -> Result<(), Self::Error> {
        let n = self.dim();
        assert_eq!(x.len(), y.len());
        for (xc, yc) in x.chunks_exact(n).zip(y.chunks_exact_mut(n)) {
            self.apply(xc, yc)?;
        }
        Ok(())
    }
}

impl<T: LinOp + ?Sized> LinOp for &T {
    type Error = T::Error;
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) -> Result<(), Self::Error> {
        (**self).apply(x, y)
    }
    fn apply_many(&self, x: &[f64], y: &mut [f64]) -> Result<(), Self::Error> {
        (**self).apply_many(x, y)
    }
}

/// A preconditioner: `z = P^-1 r`.
pub trait Precond {
    /// `z = P^-1 r`.
    fn apply(&mut self, r: &[f64], z: &mut [f64]);
}

/// No preconditioning.
pub struct Identity;
impl Precond for Identity {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
    }
}

/// A preconditioner solve `v <- P^-1 v` in place, projections included (its result lies in the
/// problem's subspace): the inner solve of a [`BorderedPrecond`].
pub trait InnerSolve {
    /// Solve in place.
    fn solve_in_place(&mut self, v: &mut [f64]);
}

/// The subspace an operator's unknowns live in: its projection (in place). The whole space by
/// default.
pub trait Subspace {
    /// Project `v` onto the subspace.
    fn project(&self, _v: &mut [f64]) {}
}

/// The borders of a [`Bordered`] operator: `k` columns `b`, `k` rows `c`, the `k x k` corner `d`.
#[derive(Clone, Debug, Default)]
pub struct Borders {
    /// The columns of `B` (each of length `n`).
    pub b: Vec<Vec<f64>>,
    /// The rows of `C` (each of length `n`).
    pub c: Vec<Vec<f64>>,
    /// `D`, row by row.
    pub d: Vec<Vec<f64>>,
}

/// The bordered operator `[[A, B], [C^T, D]]` on the subspace of `A` (module docs).
pub struct Bordered<A> {
    /// The `n x n` operator.
    pub inner: A,
    /// The columns of `B` (each of length `n`).
    cols: Vec<Vec<f64>>,
    /// The rows of `C` and their divisors.
    rows: Vec<(Vec<f64>, f64)>,
    /// `D`, `k x k`.
    corner: Vec<Vec<f64>>,
    /// `Q x` (scratch).
    w: RefCell<Vec<f64>>,
}

impl<A: LinOp + Subspace> Bordered<A> {
    /// `A` with no border yet.
    pub fn new(inner: A) -> Bordered<A> {
        let n = inner.dim();
        Bordered { inner, cols: Vec::new(), rows: Vec::new(), corner: Vec::new(), w: RefCell::new(vec![0.0; n]) }
    }

    /// Add a border: the column `b`, the row `c` (its product divided by `divisor`), and the
    /// new corner row `d_row` (its entries against every border, this one included) and
    /// column `d_col` (the earlier rows' entries against this border).
    pub fn border(mut self, b: Vec<f64>, c: Vec<f64>, divisor: f64, d_row: Vec<f64>, d_col: Vec<f64>) -> Bordered<A> {
        let k = self.cols.len();
        assert_eq!(d_row.len(), k + 1);
        assert_eq!(d_col.len(), k);
        for (row, v) in self.corner.iter_mut().zip(d_col) {
            row.push(v);
        }
        self.corner.push(d_row);
        self.cols.push(b);
        self.rows.push((c, divisor));
        self
    }

    /// The number of borders `k`.
    pub fn borders(&self) -> usize {
        self.cols.len()
    }

    /// The columns `B`, the rows `C` (already divided by their divisors) and `D`, for
    /// [`BorderedPrecond::new`].
    pub fn blocks(&self) -> Borders {
        let c = self.rows.iter().map(|(c, s)| c.iter().map(|v| v / s).collect()).collect();
        Borders { b: self.cols.clone(), c, d: self.corner.clone() }
    }
}

impl<A: LinOp + Subspace> LinOp for Bordered<A> {
    type Error = A::Error;

    fn dim(&self) -> usize {
        self.inner.dim() + self.cols.len()
    }

    fn apply(&self, z: &[f64], y: &mut [f64]) -> Result<(), A::Error> {
        let n = self.inner.dim();
        let mut w = self.w.borrow_mut();
        w.copy_from_slice(&z[..n]);
        self.inner.project(&mut w);
        self.inner.apply(&w, &mut y[..n])?;
        for (j, b) in self.cols.iter().enumerate().rev() {
            let mu = z[n + j];
            for (yi, bi) in y[..n].iter_mut().zip(b) {
                *yi += bi * mu;
            }
        }
        self.inner.project(&mut y[..n]);
        for (i, (c, s)) in self.rows.iter().enumerate() {
            let mut v = dot(c, &w) / s;
            for (j, d) in self.corner[i].iter().enumerate().rev() {
                if *d != 0.0 {
                    v += d * z[n + j];
                }
            }
            y[n + i] = v;
        }
        Ok(())
    }
}

/// The block preconditioner of `[[P, B], [C^T, D]]` by block elimination around the inner solve
/// `P^-1`: `Z = P^-1 B`, `S = D - C^T Z`, and for `[r; s]`: `mu = S^-1 (s - C^T P^-1 r)`,
/// `z = P^-1 r - Z mu`. `S` (at most `2 x 2` here) is inverted exactly; a singular `S` gives
/// `mu = 0`.
pub struct BorderedPrecond<Q: InnerSolve> {
    /// The inner solve.
    pub inner: Q,
    n: usize,
    z: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    sinv: Vec<Vec<f64>>,
}

impl<Q: InnerSolve> BorderedPrecond<Q> {
    /// The preconditioner of the blocks `b` (columns), `c` (rows) and `d` around `inner`, the
    /// first `n` unknowns being `P`'s.
    pub fn new(mut inner: Q, n: usize, b: Vec<Vec<f64>>, c: Vec<Vec<f64>>, d: Vec<Vec<f64>>) -> BorderedPrecond<Q> {
        let k = b.len();
        let z: Vec<Vec<f64>> = b
            .into_iter()
            .map(|mut col| {
                inner.solve_in_place(&mut col);
                col
            })
            .collect();
        let mut s = vec![vec![0.0; k]; k];
        for i in 0..k {
            for j in 0..k {
                s[i][j] = d[i][j] - dot(&c[i], &z[j]);
            }
        }
        BorderedPrecond { inner, n, z, c, sinv: invert_small(&s) }
    }

    /// The preconditioner of a [`Bordered`] operator's borders around `inner`.
    pub fn of<A: LinOp + Subspace>(inner: Q, op: &Bordered<A>) -> BorderedPrecond<Q> {
        let Borders { b, c, d } = op.blocks();
        BorderedPrecond::new(inner, op.inner.dim(), b, c, d)
    }
}

/// Inverse of a 0x0, 1x1 or 2x2 matrix (zero where singular).
fn invert_small(s: &[Vec<f64>]) -> Vec<Vec<f64>> {
    match s.len() {
        0 => Vec::new(),
        1 => vec![vec![if s[0][0] != 0.0 { 1.0 / s[0][0] } else { 0.0 }]],
        2 => {
            let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
            if det == 0.0 {
                return vec![vec![0.0; 2]; 2];
            }
            vec![vec![s[1][1] / det, -s[0][1] / det], vec![-s[1][0] / det, s[0][0] / det]]
        }
        k => panic!("BorderedPrecond: {k} borders (at most two)"),
    }
}

impl<Q: InnerSolve> Precond for BorderedPrecond<Q> {
    fn apply(&mut self, r: &[f64], out: &mut [f64]) {
        let n = self.n;
        let k = self.z.len();
        out[..n].copy_from_slice(&r[..n]);
        self.inner.solve_in_place(&mut out[..n]);
        let rhs: Vec<f64> = (0..k).map(|i| r[n + i] - dot(&self.c[i], &out[..n])).collect();
        let mu: Vec<f64> = (0..k).map(|i| (0..k).map(|j| self.sinv[i][j] * rhs[j]).sum()).collect();
        for j in 0..k {
            for q in 0..n {
                out[q] -= self.z[j][q] * mu[j];
            }
            out[n + j] = mu[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense `n x n` operator, on the whole space or (`true`) on mean-free vectors.
    struct Dense(Vec<f64>, usize, bool);
    impl Subspace for Dense {
        fn project(&self, v: &mut [f64]) {
            if self.2 {
                mean_free(v);
            }
        }
    }
    impl LinOp for Dense {
        type Error = ();
        fn dim(&self) -> usize {
            self.1
        }
        fn apply(&self, x: &[f64], y: &mut [f64]) -> Result<(), ()> {
            for (i, yi) in y.iter_mut().enumerate() {
                *yi = (0..self.1).map(|j| self.0[i + self.1 * j] * x[j]).sum();
            }
            Ok(())
        }
    }

    /// The exact inverse of a diagonal.
    struct DiagSolve(Vec<f64>);
    impl InnerSolve for DiagSolve {
        fn solve_in_place(&mut self, v: &mut [f64]) {
            for (vi, d) in v.iter_mut().zip(&self.0) {
                *vi /= d;
            }
        }
    }

    fn mean_free(v: &mut [f64]) {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        v.iter_mut().for_each(|x| *x -= m);
    }

    /// The bordered operator is the dense bordered matrix; with the exact inner solve its block
    /// preconditioner is its exact inverse; several right-hand sides at once equal one by one;
    /// the projection acts on the input and the output of the first block.
    #[test]
    fn bordered_operator_and_its_block_preconditioner() {
        let n = 4;
        let diag = [2.0, 3.0, 5.0, 7.0];
        let a: Vec<f64> = (0..n * n).map(|k| if k % (n + 1) == 0 { diag[k / (n + 1)] } else { 0.0 }).collect();
        let b0 = vec![1.0, 0.5, -0.25, 2.0];
        let b1 = vec![0.0, 1.0, 1.0, -1.0];
        let c0 = vec![0.3, -1.0, 0.2, 0.1];
        let c1 = vec![1.0, 2.0, 0.0, 0.5];
        let op = Bordered::new(Dense(a, n, false)).border(b0.clone(), c0.clone(), 1.0, vec![0.5], vec![]).border(
            b1.clone(),
            c1.clone(),
            2.0,
            vec![0.25, -1.0],
            vec![0.75],
        );
        assert_eq!(op.dim(), n + 2);
        // the dense matrix, column by column
        let mut m = vec![vec![0.0; n + 2]; n + 2];
        for j in 0..n + 2 {
            let mut e = vec![0.0; n + 2];
            e[j] = 1.0;
            let mut y = vec![0.0; n + 2];
            op.apply(&e, &mut y).unwrap();
            for i in 0..n + 2 {
                m[i][j] = y[i];
            }
        }
        for i in 0..n {
            assert_eq!(m[i][i], diag[i]);
            assert_eq!(m[i][n], b0[i]);
            assert_eq!(m[i][n + 1], b1[i]);
            assert_eq!(m[n][i], c0[i]);
            assert_eq!(m[n + 1][i], c1[i] / 2.0);
        }
        assert_eq!([m[n][n], m[n][n + 1], m[n + 1][n], m[n + 1][n + 1]], [0.5, 0.75, 0.25, -1.0]);
        // P = A exactly: the block preconditioner inverts the operator
        let mut pc = BorderedPrecond::of(DiagSolve(diag.to_vec()), &op);
        let x: Vec<f64> = (0..n + 2).map(|i| i as f64 - 1.5).collect();
        let mut y = vec![0.0; n + 2];
        op.apply(&x, &mut y).unwrap();
        let mut z = vec![0.0; n + 2];
        pc.apply(&y, &mut z);
        for i in 0..n + 2 {
            assert!((z[i] - x[i]).abs() < 1e-12, "{i}: {} vs {}", z[i], x[i]);
        }
        // several right-hand sides
        let xs: Vec<f64> = x.iter().chain(y.iter()).copied().collect();
        let mut ys = vec![0.0; 2 * (n + 2)];
        op.apply_many(&xs, &mut ys).unwrap();
        let mut y2 = vec![0.0; n + 2];
        op.apply(&y, &mut y2).unwrap();
        assert_eq!(&ys[..n + 2], &y[..]);
        assert_eq!(&ys[n + 2..], &y2[..]);
        // the projection: a constant first block is invisible to the operator, and its output
        // is mean-free
        let p = Bordered::new(Dense((0..n * n).map(|k| (k % 5) as f64).collect(), n, true));
        let (mut y0, mut y1) = (vec![0.0; n], vec![0.0; n]);
        p.apply(&[1.0, -2.0, 0.5, 3.0], &mut y0).unwrap();
        p.apply(&[2.0, -1.0, 1.5, 4.0], &mut y1).unwrap();
        for i in 0..n {
            assert!((y0[i] - y1[i]).abs() < 1e-12);
        }
        assert!(y0.iter().sum::<f64>().abs() < 1e-12);
    }
}
