//! The local preconditioner of the Newton–Krylov and implicit solvers.
//!
//! The Jacobian is `J = L + M K / Ca + (dM/dx · ) F / Ca` (see [`super::jacobian`]). Its stiff
//! part, which sets the condition number as the mesh is refined (membrane `~ l^-2`, bending
//! `~ k_b l^-4`), is the local one: the self-mobility times the sparse force Jacobian. So the
//! preconditioner is the sparse matrix
//!
//! `P = a I - L ⊗ I_N - (m0 / Ca) K`,
//!
//! with `m0` the self-mobility (the regularized Stokeslet's `G(0) = kappa / (2 pi^1.5)`, also the
//! Brinkman self term), `a = 1/dt` for pseudo-transient or implicit steps (`a = 0`: Newton), and
//! `K = dF/dx` assembled from the exact element stiffnesses (dual numbers). `P` is factorized once
//! per Newton step with a sparse LU with partial pivoting (faer, COLAMD ordering, sequential so the
//! result does not depend on the thread count) and applied by triangular solves.
//!
//! For the near-neutral directions of `P` (a rigid translation along the flow's neutral axis is
//! in the null space of `L` and of `K`), `a` is kept at least [`MIN_SHIFT`] times the self-mobility
//! scale so that `P` stays invertible; the bordered phase conditions of the Newton solver handle
//! those directions exactly.

use super::krylov::Precond;
use crate::model::system::System;
use crate::Vec3;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuRef, NumericLu, SymbolicLu};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, MatMut, Par};

/// Smallest diagonal shift, relative to `|L|` (keeps `P` invertible on rigid translations).
pub const MIN_SHIFT: f64 = 1e-6;

/// Errors building the preconditioner.
#[derive(Debug, thiserror::Error)]
pub enum PrecondError {
    #[error("preconditioner: {0}")]
    Factor(String),
}

/// `P^-1` by a sparse LU factorization.
pub struct SparseLuPrecond {
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    n: usize,
    stack: MemBuffer,
}

impl SparseLuPrecond {
    /// Factorize `a I - L - (m0/Ca) K` at the state `x` of `sys`.
    pub fn new(sys: &System, x: &[Vec3], m0: f64, a: f64) -> Result<SparseLuPrecond, PrecondError> {
        let n = 3 * x.len();
        let mut trip = sys.membrane.stiffness_triplets(x);
        if sys.k_b != 0.0 {
            trip.extend(sys.bending.stiffness_triplets(x));
        }
        let c = -m0 / sys.ca;
        let l = sys.flow.gradient();
        let lnorm = l.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs())).max(1.0);
        let mut a = a.max(MIN_SHIFT * lnorm);
        // P is exactly singular on a rigid translation when a equals an eigenvalue of L: nudge
        if (0..3).any(|k| (a - l[k][k]).abs() < 1e-3 * lnorm) {
            a += 2e-3 * lnorm;
        }
        let mut t: Vec<Triplet<usize, usize, f64>> =
            trip.into_iter().map(|(r, cc, v)| Triplet::new(r, cc, c * v)).collect();
        for i in 0..x.len() {
            for r in 0..3 {
                for q in 0..3 {
                    let v = if r == q { a - l[r][q] } else { -l[r][q] };
                    // keep the diagonal in the pattern even when it is zero
                    if v != 0.0 || r == q {
                        t.push(Triplet::new(3 * i + r, 3 * i + q, v));
                    }
                }
            }
        }
        let mat = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t)
            .map_err(|e| PrecondError::Factor(format!("assembly: {e:?}")))?;
        let symbolic = factorize_symbolic_lu(mat.symbolic(), Default::default())
            .map_err(|e| PrecondError::Factor(format!("symbolic LU: {e:?}")))?;
        let mut numeric = NumericLu::<usize, f64>::new();
        let par = Par::Seq;
        let mut buf = MemBuffer::try_new(symbolic.factorize_numeric_lu_scratch::<f64>(par, Default::default()))
            .map_err(|e| PrecondError::Factor(format!("memory: {e:?}")))?;
        symbolic
            .factorize_numeric_lu(&mut numeric, mat.as_ref(), par, MemStack::new(&mut buf), Default::default())
            .map_err(|e| PrecondError::Factor(format!("numeric LU: {e:?}")))?;
        let stack = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, par))
            .map_err(|e| PrecondError::Factor(format!("memory: {e:?}")))?;
        Ok(SparseLuPrecond { symbolic, numeric, n, stack })
    }

    /// Solve `P z = r` in place.
    pub fn solve_in_place(&mut self, z: &mut [f64]) {
        assert_eq!(z.len(), self.n);
        let lu = LuRef::<'_, usize, f64>::new_unchecked(&self.symbolic, &self.numeric);
        let rhs = MatMut::from_column_major_slice_mut(z, self.n, 1);
        lu.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(&mut self.stack));
    }

    pub fn dim(&self) -> usize {
        self.n
    }
}

impl Precond for SparseLuPrecond {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
        self.solve_in_place(z);
    }
}

/// The self-mobility `m0` of a kernel (its value at zero separation), or, for the Oseen tensor
/// (no self term), that of a sphere of radius `l_min / 2`: `1 / (6 pi (l_min/2))`.
pub fn self_mobility(kernel: &lamina_kernels::KernelSpec, l_min: f64) -> f64 {
    let m = kernel.tensor([0.0; 3])[0][0];
    if m.is_finite() && m > 0.0 {
        m
    } else {
        1.0 / (3.0 * std::f64::consts::PI * l_min)
    }
}
