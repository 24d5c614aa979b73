//! The Jacobian on the shape subspace as a dense matrix, and its shifted LU: the eigensolver's
//! shift-invert solves by factorization instead of GMRES, where the mobility is the direct sum
//! and the matrix fits ([`DenseJc::assemble`]).
//!
//! # Assembly
//! With `K = dF/dx` (the sparse element stiffnesses of [`crate::model::material::Membrane`]
//! and [`crate::model::bending::Bending`], exact by dual numbers, the same as the products'
//! `K w`), the Jacobian of [`super::jacobian`] is, block `(i, j)` (3x3, nodes `i`, `j`),
//!
//! `J_ij = delta_ij (L + sum_k T_ik) - T_ij + sum_m G(x_i - x_m) K_mj / Ca`,
//!
//! with `G` the kernel's tensor (`G(0)` its self mobility, [`lamina_kernels::KernelSpec::tensor`]),
//! `T_ij` the geometric block ([`super::jacobian::geometric_block`] at `x_i - x_j` with the force
//! `F_j / Ca`; zero at `i = j`) and `L` the flow gradient: the same terms as
//! [`crate::model::system::System::jvp`] with the exact geometric sum, so `J w` agrees with the
//! product to round-off (tested in `tests/eigs_dense.rs`). Each node's three rows are built by
//! one task from its own pairs in a fixed order (thread-count independent): `N^2` kernel tensors,
//! `N^2` geometric blocks and `3 N nnz(K)` multiply-adds. Then `J_c = P_c J P_c` (the per-component
//! means of the columns, then of the rows, removed: `O(N^2)`).
//!
//! # Cost and limit
//! Memory `72 N^2` bytes for `J_c` and as much for each factorization: refused above
//! [`DenseJc::MAX_BYTES`] (as [`super::jacobian::GeometricBlocks`]: about 1900 nodes). The
//! LU with partial pivoting (faer, sequential: the result does not depend on the thread count)
//! costs `(2/3) (3N)^3` flops, each solve `2 (3N)^2`. The pair evaluations of the assembly are
//! those of two mobility applications (one for the tensors, one for the geometric blocks):
//! [`DenseJc::APPLICATIONS`], what the eigensolver counts for it.

use super::jacobian::{geometric_block, LinPoint};
use crate::model::system::System;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::{Conj, Mat, Par};
use rayon::prelude::*;

/// `J_c` at one linearization point, dense (see the module docs).
pub struct DenseJc {
    n3: usize,
    /// `J_c`, column-major.
    jc: Mat<f64>,
}

/// The LU factorization of `sigma I - J_c` ([`DenseJc::shifted_lu`]).
pub struct ShiftedLu {
    sigma: f64,
    lu: Mat<f64>,
    fwd: Vec<usize>,
    bwd: Vec<usize>,
    stack: MemBuffer,
}

impl DenseJc {
    /// The largest `J_c` accepted, in bytes (256 MiB).
    pub const MAX_BYTES: usize = 256 << 20;

    /// Mobility applications the assembly is counted as (module docs).
    pub const APPLICATIONS: usize = 2;

    /// Assemble `J_c` at `lp` (module docs); `None` where the mobility is not the direct sum or
    /// the matrix is larger than [`Self::MAX_BYTES`].
    pub fn assemble(sys: &System, lp: &LinPoint) -> Option<DenseJc> {
        let n = lp.x.len();
        let kernel = sys.mobility().direct_kernel(n)?;
        let n3 = 3 * n;
        if n == 0 || n3.checked_mul(n3)?.checked_mul(8)? > Self::MAX_BYTES {
            return None;
        }
        let k = stiffness_rows(sys, &lp.x);
        let l = sys.flow().gradient();
        let (x, f) = (&lp.x, &lp.force);
        // row-major: node i's three rows are one chunk
        let mut rows = vec![0.0; n3 * n3];
        rows.par_chunks_mut(3 * n3).enumerate().for_each(|(i, strip)| {
            for q in 0..3 {
                for c in 0..3 {
                    strip[q * n3 + 3 * i + c] += l[q][c];
                }
            }
            for j in 0..n {
                let d = [x[i][0] - x[j][0], x[i][1] - x[j][1], x[i][2] - x[j][2]];
                let g = kernel.tensor(d);
                // sum_m G_im K_mj: the rows of K at node j, times the columns of G_ij
                for qq in 0..3 {
                    for &(col, v) in &k[3 * j + qq] {
                        for r in 0..3 {
                            strip[r * n3 + col] += g[r][qq] * v;
                        }
                    }
                }
                if j != i && (d[0] != 0.0 || d[1] != 0.0 || d[2] != 0.0) {
                    let t = geometric_block(&kernel, d, f[j]);
                    for q in 0..3 {
                        for c in 0..3 {
                            strip[q * n3 + 3 * i + c] += t[q][c];
                            strip[q * n3 + 3 * j + c] -= t[q][c];
                        }
                    }
                }
            }
        });
        project_rows_and_columns(&mut rows, n);
        let jc = Mat::<f64>::from_fn(n3, n3, |r, c| rows[r * n3 + c]);
        Some(DenseJc { n3, jc })
    }

    /// The dimension `3N`.
    pub fn dim(&self) -> usize {
        self.n3
    }

    /// `y = J_c x`.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        let n3 = self.n3;
        y.iter_mut().for_each(|v| *v = 0.0);
        for (c, &xc) in x.iter().enumerate().take(n3) {
            if xc == 0.0 {
                continue;
            }
            let col = self.jc.col_as_slice(c);
            for (r, yr) in y.iter_mut().enumerate() {
                *yr += col[r] * xc;
            }
        }
    }

    /// The LU factorization of `sigma I - J_c` (sequential, partial pivoting).
    pub fn shifted_lu(&self, sigma: f64) -> ShiftedLu {
        let n3 = self.n3;
        let mut lu = Mat::<f64>::from_fn(n3, n3, |r, c| if r == c { sigma } else { 0.0 } - self.jc[(r, c)]);
        let mut fwd = vec![0usize; n3];
        let mut bwd = vec![0usize; n3];
        let mut buf = MemBuffer::new(faer::linalg::lu::partial_pivoting::factor::lu_in_place_scratch::<usize, f64>(
            n3,
            n3,
            Par::Seq,
            Default::default(),
        ));
        let _ = faer::linalg::lu::partial_pivoting::factor::lu_in_place(
            lu.as_mut(),
            &mut fwd,
            &mut bwd,
            Par::Seq,
            MemStack::new(&mut buf),
            Default::default(),
        );
        let stack = MemBuffer::new(faer::linalg::lu::partial_pivoting::solve::solve_in_place_scratch::<usize, f64>(
            n3,
            1,
            Par::Seq,
        ));
        ShiftedLu { sigma, lu, fwd, bwd, stack }
    }
}

impl ShiftedLu {
    /// Solve `(sigma I - J_c) w = x`; returns the relative residual `|(sigma I - J_c) w - x| /
    /// |x|` (computed with `jc`; not finite where the factorization is singular).
    pub fn solve(&mut self, jc: &DenseJc, x: &[f64], w: &mut [f64]) -> f64 {
        let n3 = jc.n3;
        let mut rhs = Mat::<f64>::from_fn(n3, 1, |r, _| x[r]);
        let perm = faer::perm::PermRef::new_checked(&self.fwd, &self.bwd, n3);
        faer::linalg::lu::partial_pivoting::solve::solve_in_place_with_conj(
            self.lu.as_ref(),
            self.lu.as_ref(),
            perm,
            Conj::No,
            rhs.as_mut(),
            Par::Seq,
            MemStack::new(&mut self.stack),
        );
        for (r, wr) in w.iter_mut().enumerate().take(n3) {
            *wr = rhs[(r, 0)];
        }
        let mut jw = vec![0.0; n3];
        jc.apply(w, &mut jw);
        let (mut rr, mut xx) = (0.0, 0.0);
        for r in 0..n3 {
            let e = self.sigma * w[r] - jw[r] - x[r];
            rr += e * e;
            xx += x[r] * x[r];
        }
        (rr / xx.max(1e-300)).sqrt()
    }
}

/// The rows of `K / Ca` (membrane and bending, duplicates summed in their order): for each row,
/// its `(column, value)` entries by column.
fn stiffness_rows(sys: &System, x: &[crate::Vec3]) -> Vec<Vec<(usize, f64)>> {
    let mut trip = sys.membrane().stiffness_triplets(x);
    if sys.k_b() != 0.0 {
        trip.extend(sys.bending().stiffness_triplets(x));
    }
    let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); 3 * x.len()];
    for (r, c, v) in trip {
        rows[r].push((c, v));
    }
    let s = sys.inv_ca();
    for row in rows.iter_mut() {
        // stable: equal columns keep their order, so the sums are deterministic
        row.sort_by_key(|e| e.0);
        let mut merged: Vec<(usize, f64)> = Vec::with_capacity(row.len());
        for &(c, v) in row.iter() {
            match merged.last_mut() {
                Some(m) if m.0 == c => m.1 += v,
                _ => merged.push((c, v)),
            }
        }
        merged.iter_mut().for_each(|m| m.1 *= s);
        *row = merged;
    }
    rows
}

/// `J <- P_c J P_c` on a row-major `3N x 3N` matrix: the per-component mean of each row's
/// entries (over the nodes, column side), then of each column's (row side), removed.
fn project_rows_and_columns(a: &mut [f64], n: usize) {
    let n3 = 3 * n;
    let inv = 1.0 / n as f64;
    // J P: each row minus its per-component mean over the column nodes
    for row in a.chunks_mut(n3) {
        for c in 0..3 {
            let mut m = 0.0;
            for j in 0..n {
                m += row[3 * j + c];
            }
            m *= inv;
            for j in 0..n {
                row[3 * j + c] -= m;
            }
        }
    }
    // P (J P): each column minus its per-component mean over the row nodes
    let mut mean = vec![0.0; 3 * n3];
    for i in 0..n {
        for q in 0..3 {
            let row = &a[(3 * i + q) * n3..(3 * i + q + 1) * n3];
            for (col, &v) in row.iter().enumerate() {
                mean[q * n3 + col] += v;
            }
        }
    }
    mean.iter_mut().for_each(|m| *m *= inv);
    for i in 0..n {
        for q in 0..3 {
            let row = &mut a[(3 * i + q) * n3..(3 * i + q + 1) * n3];
            for (col, v) in row.iter_mut().enumerate() {
                *v -= mean[q * n3 + col];
            }
        }
    }
}
