//! A coarse-mesh correction for the local preconditioner ([`super::local`]): the second level
//! of a two-level preconditioner.
//!
//! # Why
//! The local preconditioner `P = a I - L - (m0/Ca) K` replaces the mobility by its self term
//! `m0`. For a displacement of wavelength `lambda` the mobility of a sheet is larger than `m0` by
//! about `lambda / h` (the far field of the neighbours adds up), so the preconditioned operator
//! `J P^-1` has a spread of about `1 / h` (the number of rings), and GMRES iterations per Newton
//! step grow with the mesh: 7, 13, 15, 30 at 10, 20, 40, 80 rings (validation/newton). The
//! smooth modes are the ones the local part gets wrong, and they are the ones a coarse mesh
//! resolves.
//!
//! # What
//! A coarse mesh of the same rest shape (`n_c` nodes, a few hundred) carries the same model:
//! the same law, bending constant, flow and `Ca`, and the kernel with the regularization of the
//! coarse mesh's own spacing (`kappa l_min` fixed). Its Jacobian is assembled densely and
//! exactly (no Krylov, no differences):
//!
//! `A_c = a I - (L + M_c K_c / Ca + G_c)`,
//!
//! `M_c` the dense mobility matrix, `K_c` the sparse force Jacobian, `G_c` the geometric term
//! `(dM/dx ·) F` by the kernel's derivative (pair blocks of [`crate::solve::jacobian::geometric_block`]),
//! at the coarse state `X_c = R x` (the fine state restricted). The three exactly neutral rigid
//! translations (the fine solvers project them out) are removed by a rank-3 update so `A_c` is
//! invertible; it is factorized by a dense LU with partial pivoting (sequential: the result does
//! not depend on the thread count).
//!
//! Transfers, with the rest meshes laid in one plane:
//! * prolongation `Pr`: linear interpolation in the coarse rest triangle holding a fine rest node
//!   (barycentric weights; a fine node outside every coarse triangle, on a disc's rim, takes the
//!   nearest one's, extrapolated);
//! * restriction `R = (Pr^T W Pr)^-1 Pr^T W`, `W` the fine lumped (rest) nodal areas: the
//!   L2 projection onto the coarse space, so `R Pr = I` and smooth fields (velocities and
//!   positions alike) keep their values.
//!
//! The correction (`apply`): with `P^-1` the local preconditioner,
//!
//! `z = Pr A_c^-1 R r + P^-1 (r - Pr R r)`.
//!
//! This is the multiplicative two-level cycle (coarse solve, then the local one on what is
//! left) with the fine residual after the coarse step, `r - J Pr A_c^-1 R r`, approximated on the
//! coarse level by `r - Pr R r`, so no fine Jacobian product is spent. The local part never sees
//! the smooth part of the residual, on which it overshoots by the factor `lambda / h`.
//!
//! Validity: rest meshes that are flat (the generated disc, square and rectangle; any planar
//! sheet with a coarse version of the same outline). It is a preconditioner: GMRES converges to
//! the same tolerance with or without it, only in fewer iterations (measured in
//! validation/newton/README.md, "Coarse correction").

use super::shift::shifted;
use crate::model::bending::Bending;
use crate::model::material::Membrane;
use crate::model::mesh::Mesh;
use crate::model::system::System;
use crate::model::transfer::{dot3, plane_transfer, sub, tri_area2, PlaneTransfer, TransferError};
use crate::solve::jacobian::geometric_block;
use crate::Vec3;
use lamina_kernels::KernelSpec;
use rayon::prelude::*;

/// Errors building a coarse space.
#[derive(Debug, thiserror::Error)]
pub enum CoarseError {
    /// The two rest meshes do not make one flat outline.
    #[error("coarse correction: {0}")]
    Transfer(#[from] TransferError),
    /// Some coarse node has no fine node in its triangles.
    #[error("coarse correction: the coarse mass matrix is singular (a coarse node carries no fine node)")]
    SingularMass,
}

/// The coarse mesh, its kernel and the transfer operators (fixed for a run).
#[derive(Debug)]
pub struct CoarseSpace {
    mesh: Mesh,
    kernel: KernelSpec,
    /// Fine node `i` = `sum_k p_w[i][k] * coarse node p_idx[i][k]`.
    p_idx: Vec<[usize; 3]>,
    p_w: Vec<[f64; 3]>,
    /// Fine lumped rest areas.
    wf: Vec<f64>,
    /// LU of the coarse mass matrix `Pr^T W Pr` (`n_c x n_c`).
    mass: DenseLu,
}

/// A coarse operator factorized at one state and shift.
#[derive(Debug)]
pub struct CoarseFactor {
    lu: DenseLu,
}

impl CoarseSpace {
    /// The coarse space of `fine` (the rest mesh of the system) on the coarse rest mesh `coarse`,
    /// with the coarse mesh's kernel. Both rest meshes must be flat and lie in the same plane.
    pub fn new(fine: &Mesh, coarse: Mesh, kernel: KernelSpec) -> Result<CoarseSpace, CoarseError> {
        let PlaneTransfer { fine: fine2, idx: p_idx, w: p_w } = plane_transfer(fine, &coarse)?;
        let mut wf = vec![0.0; fine.nodes.len()];
        for t in &fine.tris {
            let a = tri_area2(fine2[t[0]], fine2[t[1]], fine2[t[2]]).abs() / 3.0;
            for &i in t {
                wf[i] += a;
            }
        }
        let nc = coarse.nodes.len();
        let mut m = vec![0.0; nc * nc];
        for i in 0..fine.nodes.len() {
            for a in 0..3 {
                for b in 0..3 {
                    m[p_idx[i][a] + nc * p_idx[i][b]] += wf[i] * p_w[i][a] * p_w[i][b];
                }
            }
        }
        let mass = DenseLu::new(m, nc).ok_or(CoarseError::SingularMass)?;
        Ok(CoarseSpace { mesh: coarse, kernel, p_idx, p_w, wf, mass })
    }

    pub fn n_coarse(&self) -> usize {
        self.mesh.nodes.len()
    }

    pub fn n_fine(&self) -> usize {
        self.p_idx.len()
    }

    /// `out (3 n_c) = R v (3 n_f)`, componentwise.
    pub fn restrict(&self, v: &[f64], out: &mut [f64]) {
        let nc = self.n_coarse();
        let mut b = vec![0.0; 3 * nc];
        for i in 0..self.n_fine() {
            for a in 0..3 {
                let w = self.wf[i] * self.p_w[i][a];
                let c = self.p_idx[i][a];
                for q in 0..3 {
                    b[q * nc + c] += w * v[3 * i + q];
                }
            }
        }
        // the three components at once: b is the column-major nc x 3 right-hand side
        self.mass.solve_in_place(&mut b);
        for c in 0..nc {
            for q in 0..3 {
                out[3 * c + q] = b[q * nc + c];
            }
        }
    }

    /// `out (3 n_f) = Pr v (3 n_c)`.
    pub fn prolong(&self, v: &[f64], out: &mut [f64]) {
        for i in 0..self.n_fine() {
            for q in 0..3 {
                let mut s = 0.0;
                for a in 0..3 {
                    s += self.p_w[i][a] * v[3 * self.p_idx[i][a] + q];
                }
                out[3 * i + q] = s;
            }
        }
    }

    /// Assemble and factorize `A_c = a I - J_c` at the fine state `x` of `sys` (law, bending,
    /// flow and `Ca` are read from `sys`; `geometric = false` leaves out the geometric term). `None` where the coarse state is not valid (an
    /// inverted coarse element) or `A_c` is singular: the caller then goes without.
    pub fn factor(&self, sys: &System, x: &[Vec3], a: f64, geometric: bool) -> Option<CoarseFactor> {
        let n3 = 3 * self.n_coarse();
        let jac = self.assemble(sys, x, a, geometric)?;
        DenseLu::new(jac, n3).map(|lu| CoarseFactor { lu })
    }

    /// The dense coarse operator `A_c` of [`CoarseSpace::factor`] (column major, `3 n_c`
    /// square), before its factorization.
    pub fn assemble(&self, sys: &System, x: &[Vec3], a: f64, geometric: bool) -> Option<Vec<f64>> {
        let nc = self.n_coarse();
        let n3 = 3 * nc;
        let mut xc = vec![0.0; n3];
        self.restrict(x.as_flattened(), &mut xc);
        let xc: Vec<Vec3> = xc.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let membrane = Membrane::new(&self.mesh, sys.membrane().law()).ok()?;
        let mut force = vec![[0.0; 3]; nc];
        membrane.add_forces(&xc, &mut force).ok()?;
        let bending = (sys.k_b() != 0.0).then(|| Bending::new(&self.mesh, sys.k_b()));
        if let Some(b) = &bending {
            b.add_forces(&xc, &mut force);
        }
        let inv_ca = sys.inv_ca();
        for f in force.iter_mut() {
            for v in f.iter_mut() {
                *v *= inv_ca;
            }
        }
        // dense mobility, column major (symmetric)
        // (every parallel loop below writes its own columns, each in a fixed order: the result
        // does not depend on the thread count)
        let mut mob = vec![0.0; n3 * n3];
        mob.par_chunks_mut(3 * n3).enumerate().for_each(|(j, cols)| {
            for i in 0..nc {
                let d = sub(xc[i], xc[j]);
                let g = self.kernel.tensor(d);
                for r in 0..3 {
                    for c in 0..3 {
                        cols[(3 * i + r) + n3 * c] = g[r][c];
                    }
                }
            }
        });
        // J = M K / Ca + geometric + L
        let mut jac = vec![0.0; n3 * n3];
        let mut k = membrane.stiffness_triplets(&xc);
        if let Some(b) = &bending {
            k.extend(b.stiffness_triplets(&xc));
        }
        // K summed densely first (the element triplets repeat each entry many times); then, per
        // nonzero 3x3 node block K_jc, the three columns of node c of M K / Ca gain
        // M[:, node j] K_jc / Ca (M symmetric: its columns are contiguous rows too). A block at a
        // time reads each column of M once per block instead of once per entry.
        let mut kd = vec![0.0; n3 * n3];
        for &(r, c, v) in &k {
            kd[r + n3 * c] += v * inv_ca;
        }
        drop(k);
        jac.par_chunks_mut(3 * n3).enumerate().for_each(|(cn, jcols)| {
            for jn in 0..nc {
                let mut b = [[0.0; 3]; 3];
                let mut any = false;
                for (q, row) in b.iter_mut().enumerate() {
                    for (p, v) in row.iter_mut().enumerate() {
                        *v = kd[(3 * jn + q) + n3 * (3 * cn + p)];
                        any |= *v != 0.0;
                    }
                }
                if !any {
                    continue;
                }
                let (m0, m1, m2) = (
                    &mob[n3 * (3 * jn)..n3 * (3 * jn + 1)],
                    &mob[n3 * (3 * jn + 1)..n3 * (3 * jn + 2)],
                    &mob[n3 * (3 * jn + 2)..n3 * (3 * jn + 3)],
                );
                for (p, col) in jcols.chunks_exact_mut(n3).enumerate() {
                    let (b0, b1, b2) = (b[0][p], b[1][p], b[2][p]);
                    for ((o, x0), (x1, x2)) in col.iter_mut().zip(m0).zip(m1.iter().zip(m2)) {
                        *o += x0 * b0 + x1 * b1 + x2 * b2;
                    }
                }
            }
        });
        drop(kd);
        if geometric {
            // the pair blocks T(i, j) (row i), then per column block c: -T(i, c) off the diagonal
            // and the row sum of T(c, .) on it
            let t: Vec<Vec<[[f64; 3]; 3]>> = (0..nc)
                .into_par_iter()
                .map(|i| {
                    (0..nc)
                        .map(|j| {
                            let d = sub(xc[i], xc[j]);
                            if i == j || dot3(d, d) == 0.0 {
                                [[0.0; 3]; 3]
                            } else {
                                geometric_block(&self.kernel, d, force[j])
                            }
                        })
                        .collect()
                })
                .collect();
            jac.par_chunks_mut(3 * n3).enumerate().for_each(|(cn, jcols)| {
                for (i, ti) in t.iter().enumerate() {
                    let tb = &ti[cn];
                    for r in 0..3 {
                        for c in 0..3 {
                            jcols[(3 * i + r) + n3 * c] -= tb[r][c];
                        }
                    }
                }
                for tb in &t[cn] {
                    for r in 0..3 {
                        for c in 0..3 {
                            jcols[(3 * cn + r) + n3 * c] += tb[r][c];
                        }
                    }
                }
            });
        }
        let l = sys.flow().gradient();
        let a = shifted(a, &l);
        for i in 0..nc {
            for r in 0..3 {
                for c in 0..3 {
                    jac[(3 * i + r) + n3 * (3 * i + c)] += l[r][c];
                }
            }
        }
        // A = a I - J, plus sigma u_k u_k^T on the three translations
        for v in jac.iter_mut() {
            *v = -*v;
        }
        let mut diag = 0.0;
        for d in 0..n3 {
            jac[d + n3 * d] += a;
            diag += jac[d + n3 * d].abs();
        }
        let sigma = (diag / n3 as f64).max(f64::MIN_POSITIVE) / nc as f64;
        for q in 0..3 {
            for i in 0..nc {
                for j in 0..nc {
                    jac[(3 * i + q) + n3 * (3 * j + q)] += sigma;
                }
            }
        }
        Some(jac)
    }

    /// `z = Pr A_c^-1 R r + Q P^-1 Q r` (module docs), with `local` solving `P z = r` in place.
    /// The coarse solve and the local one are independent and run side by side (`rayon::join`;
    /// each is sequential, so the result does not depend on the thread count).
    pub fn apply(&self, f: &CoarseFactor, r: &[f64], z: &mut [f64], local: impl FnOnce(&mut [f64]) + Send) {
        let nc = self.n_coarse();
        let mut rc = vec![0.0; 3 * nc];
        self.restrict(r, &mut rc);
        let mut smooth = vec![0.0; r.len()];
        self.prolong(&rc, &mut smooth);
        for ((zi, ri), si) in z.iter_mut().zip(r).zip(&smooth) {
            *zi = ri - si;
        }
        rayon::join(|| local(z), || f.lu.solve_in_place(&mut rc));
        // keep only the local solve's rough part: the coarse solve owns the smooth one
        let mut zc = vec![0.0; 3 * nc];
        self.restrict(z, &mut zc);
        self.prolong(&zc, &mut smooth);
        for (zi, si) in z.iter_mut().zip(&smooth) {
            *zi -= si;
        }
        self.prolong(&rc, &mut smooth);
        for (zi, si) in z.iter_mut().zip(&smooth) {
            *zi += si;
        }
    }
}

/// Pivots below this fraction of the largest (in modulus) make a coarse operator count as
/// singular ([`DenseLu::new`]).
const PIVOT_TOL: f64 = 1e-14;

/// faer's dense LU with partial pivoting (`faer::linalg::lu::partial_pivoting`: the factorization
/// in place and the permuted triangular solves), run sequentially (`Par::Seq`, not faer's global
/// parallelism) so that the result does not depend on the thread count.
#[derive(Debug)]
struct DenseLu {
    /// `L` (unit lower, below the diagonal) and `U` (upper) packed in one matrix.
    lu: faer::Mat<f64>,
    /// The row permutation.
    perm: faer::perm::Perm<usize>,
}

impl DenseLu {
    /// Factorize the column-major `n x n` matrix `a`; `None` where a pivot is below
    /// [`PIVOT_TOL`] times the largest one (or none is finite and positive).
    fn new(a: Vec<f64>, n: usize) -> Option<DenseLu> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::factor::{lu_in_place, lu_in_place_scratch};
        let mut lu = faer::Mat::<f64>::from_fn(n, n, |i, j| a[i + n * j]);
        let mut fwd = vec![0usize; n];
        let mut bwd = vec![0usize; n];
        let mut buf = MemBuffer::new(lu_in_place_scratch::<usize, f64>(n, n, faer::Par::Seq, Default::default()));
        lu_in_place(lu.as_mut(), &mut fwd, &mut bwd, faer::Par::Seq, MemStack::new(&mut buf), Default::default());
        let dmax = (0..n).fold(0.0f64, |m, i| m.max(lu[(i, i)].abs()));
        if !(dmax.is_finite() && dmax > 0.0) || (0..n).any(|i| lu[(i, i)].abs() <= PIVOT_TOL * dmax) {
            return None;
        }
        let perm = faer::perm::Perm::new_checked(fwd.into_boxed_slice(), bwd.into_boxed_slice(), n);
        Some(DenseLu { lu, perm })
    }

    /// Solve `A x = b` in place for the `b.len() / n` right-hand sides of `b` (column major).
    fn solve_in_place(&self, b: &mut [f64]) {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::solve::{solve_in_place_scratch, solve_in_place_with_conj};
        let n = self.lu.nrows();
        let k = b.len() / n;
        let rhs = faer::MatMut::from_column_major_slice_mut(b, n, k);
        let mut buf = MemBuffer::new(solve_in_place_scratch::<usize, f64>(n, k, faer::Par::Seq));
        // the triangular solves read only their triangle of the packed factors
        solve_in_place_with_conj(
            self.lu.as_ref(),
            self.lu.as_ref(),
            self.perm.as_ref(),
            faer::Conj::No,
            rhs,
            faer::Par::Seq,
            MemStack::new(&mut buf),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// faer's dense LU solves a nonsymmetric system (sizes below and above faer's blocking, so
    /// the packed factors are read by the blocked triangular solves too), several right-hand
    /// sides at once as one by one, bitwise the same on 1 and 2 threads; a singular matrix is
    /// refused.
    #[test]
    fn dense_lu_solves() {
        for n in [7usize, 150] {
            let a: Vec<f64> = (0..n * n)
                .map(|k| ((k * 37 % 11) as f64 - 5.0) + if k % (n + 1) == 0 { 3.0 + n as f64 } else { 0.0 })
                .collect();
            let x: Vec<f64> = (0..2 * n).map(|i| i as f64 * 0.1 - 2.5).collect();
            let mut b = vec![0.0; 2 * n];
            for c in 0..2 {
                for i in 0..n {
                    for j in 0..n {
                        b[c * n + i] += a[i + n * j] * x[c * n + j];
                    }
                }
            }
            let solve = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| {
                    let lu = DenseLu::new(a.clone(), n).unwrap();
                    let mut both = b.clone();
                    lu.solve_in_place(&mut both);
                    let mut one = b[n..].to_vec();
                    lu.solve_in_place(&mut one);
                    (both, one)
                })
            };
            let (both, one) = solve(1);
            for i in 0..2 * n {
                assert!((both[i] - x[i]).abs() < 1e-10, "n = {n}, {i}: {} vs {}", both[i], x[i]);
            }
            for i in 0..n {
                assert!((one[i] - x[n + i]).abs() < 1e-10, "n = {n}, {i}: {} vs {}", one[i], x[n + i]);
            }
            let (both2, one2) = solve(2);
            assert!(both.iter().zip(&both2).all(|(p, q)| p.to_bits() == q.to_bits()), "n = {n}: threads");
            assert!(one.iter().zip(&one2).all(|(p, q)| p.to_bits() == q.to_bits()), "n = {n}: threads");
        }
        // rank one: refused
        let n = 5;
        let a: Vec<f64> = (0..n * n).map(|k| ((k % n) + 1) as f64 * ((k / n) + 1) as f64).collect();
        assert!(DenseLu::new(a, n).is_none());
    }

    #[test]
    fn restriction_inverts_prolongation_and_keeps_linear_fields() {
        let fine = Mesh::disc(12).unwrap();
        let coarse = Mesh::disc(4).unwrap();
        let sp = CoarseSpace::new(&fine, coarse.clone(), KernelSpec::Regularized { kappa: 10.0 }).unwrap();
        let nc = sp.n_coarse();
        // R Pr = I
        let v: Vec<f64> = (0..3 * nc).map(|k| ((k * 13 % 7) as f64) - 3.0).collect();
        let mut f = vec![0.0; 3 * sp.n_fine()];
        sp.prolong(&v, &mut f);
        let mut back = vec![0.0; 3 * nc];
        sp.restrict(&f, &mut back);
        for k in 0..3 * nc {
            assert!((back[k] - v[k]).abs() < 1e-10, "R Pr v != v at {k}");
        }
        // a linear field restricted then prolonged is itself (inside the coarse outline)
        let lin = |p: Vec3| [1.0 + 2.0 * p[0] - p[1], 0.5 * p[1], p[0] + p[1]];
        let lf: Vec<f64> = fine.nodes.iter().flat_map(|p| lin(*p)).collect();
        let mut lc = vec![0.0; 3 * nc];
        sp.restrict(&lf, &mut lc);
        for (c, p) in coarse.nodes.iter().enumerate() {
            let e = lin(*p);
            for q in 0..3 {
                assert!((lc[3 * c + q] - e[q]).abs() < 1e-9, "node {c}: {} vs {}", lc[3 * c + q], e[q]);
            }
        }
    }

    #[test]
    fn a_curved_rest_mesh_is_refused() {
        let fine = Mesh::disc(6).unwrap();
        let mut bent = fine.clone();
        for p in bent.nodes.iter_mut() {
            p[2] = 0.1 * p[0] * p[0];
        }
        let coarse = Mesh::disc(3).unwrap();
        let e = CoarseSpace::new(&bent, coarse, KernelSpec::Oseen).unwrap_err();
        assert!(e.to_string().contains("not flat"), "{e}");
    }
}
