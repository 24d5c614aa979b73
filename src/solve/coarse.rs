//! A coarse-mesh correction for the local preconditioner ([`super::precond`]): the second level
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
//! `(dM/dx ·) F` by the kernel's derivative (pair blocks of [`super::jacobian::geometric_block`]),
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

use super::jacobian::geometric_block;
use crate::model::bending::Bending;
use crate::model::material::Membrane;
use crate::model::mesh::Mesh;
use crate::model::system::System;
use crate::Vec3;
use lamina_kernels::KernelSpec;
use rayon::prelude::*;

/// Errors building a coarse space.
#[derive(Debug, thiserror::Error)]
pub enum CoarseError {
    #[error("coarse correction: {0}")]
    Invalid(String),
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
        let (fine2, p_idx, p_w) = plane_transfer(fine, &coarse)?;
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
        let mass = DenseLu::new(m, nc).ok_or_else(|| {
            CoarseError::Invalid("the coarse mass matrix is singular (a coarse node carries no fine node)".into())
        })?;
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
        for q in 0..3 {
            self.mass.solve_in_place(&mut b[q * nc..(q + 1) * nc]);
        }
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
        let a = super::precond::shifted(a, &l);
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

/// A dense LU with partial pivoting (column major; sequential, faer's kernel).
#[derive(Debug)]
struct DenseLu {
    lu: faer::Mat<f64>,
    /// `perm[i]`: the original row at position `i`.
    perm: Vec<usize>,
}

impl DenseLu {
    fn new(a: Vec<f64>, n: usize) -> Option<DenseLu> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::factor::{lu_in_place, lu_in_place_scratch};
        let mut lu = faer::Mat::<f64>::from_fn(n, n, |i, j| a[i + n * j]);
        let mut perm = vec![0usize; n];
        let mut perm_inv = vec![0usize; n];
        let mut buf = MemBuffer::new(lu_in_place_scratch::<usize, f64>(n, n, faer::Par::Seq, Default::default()));
        lu_in_place(lu.as_mut(), &mut perm, &mut perm_inv, faer::Par::Seq, MemStack::new(&mut buf), Default::default());
        let dmax = (0..n).fold(0.0f64, |m, i| m.max(lu[(i, i)].abs()));
        if !(dmax.is_finite() && dmax > 0.0) || (0..n).any(|i| lu[(i, i)].abs() <= 1e-14 * dmax) {
            return None;
        }
        Some(DenseLu { lu, perm })
    }

    fn solve_in_place(&self, b: &mut [f64]) {
        let n = self.perm.len();
        let mut y: Vec<f64> = self.perm.iter().map(|&p| b[p]).collect();
        for j in 0..n {
            let yj = y[j];
            if yj != 0.0 {
                let col = self.lu.col(j);
                for i in j + 1..n {
                    y[i] -= col[i] * yj;
                }
            }
        }
        for j in (0..n).rev() {
            let col = self.lu.col(j);
            y[j] /= col[j];
            let yj = y[j];
            if yj != 0.0 {
                for i in 0..j {
                    y[i] -= col[i] * yj;
                }
            }
        }
        b.copy_from_slice(&y);
    }
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot3(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn extent(x: &[Vec3]) -> f64 {
    let mut m = 0.0f64;
    for p in x {
        for v in p {
            m = m.max(v.abs());
        }
    }
    m
}

fn tri_area2(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
}

/// The plane of a flat mesh: a point and two orthonormal in-plane axes (from its largest
/// triangle's normal).
fn plane_of(m: &Mesh) -> Result<(Vec3, Vec3, Vec3), CoarseError> {
    let mut best = (0.0, [0.0; 3]);
    for t in &m.tris {
        let (a, b, c) = (m.nodes[t[0]], m.nodes[t[1]], m.nodes[t[2]]);
        let (u, v) = (sub(b, a), sub(c, a));
        let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
        let s = dot3(n, n);
        if s > best.0 {
            best = (s, n);
        }
    }
    if best.0 == 0.0 {
        return Err(CoarseError::Invalid("the rest mesh has no triangle of positive area".into()));
    }
    let s = best.0.sqrt();
    let n = [best.1[0] / s, best.1[1] / s, best.1[2] / s];
    // e1: the axis least aligned with n, made orthogonal
    let k = (0..3).min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs())).unwrap_or(0);
    let mut e1 = [0.0; 3];
    e1[k] = 1.0;
    let d = dot3(e1, n);
    let e1 = sub(e1, [d * n[0], d * n[1], d * n[2]]);
    let s1 = dot3(e1, e1).sqrt();
    let e1 = [e1[0] / s1, e1[1] / s1, e1[2] / s1];
    let e2 = [n[1] * e1[2] - n[2] * e1[1], n[2] * e1[0] - n[0] * e1[2], n[0] * e1[1] - n[1] * e1[0]];
    Ok((m.nodes[0], e1, e2))
}

/// Barycentric weights of `p` in triangle `(a, b, c)`.
fn bary(p: [f64; 2], a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Option<[f64; 3]> {
    let d = tri_area2(a, b, c);
    if d == 0.0 {
        return None;
    }
    let l1 = tri_area2(p, b, c) / d;
    let l2 = tri_area2(a, p, c) / d;
    Some([l1, l2, 1.0 - l1 - l2])
}

/// Fine rest nodes in the plane of two flat rest meshes, and the linear interpolation from the
/// coarse one (fine node `i` = `sum_k w[i][k]` coarse node `idx[i][k]`; see [`locate`]): the
/// fine nodes as 2-D points, then `idx`, `w`.
#[allow(clippy::type_complexity)]
fn plane_transfer(fine: &Mesh, coarse: &Mesh) -> Result<(Vec<[f64; 2]>, Vec<[usize; 3]>, Vec<[f64; 3]>), CoarseError> {
    let (origin, e1, e2) = plane_of(fine)?;
    let tol = 1e-9 * (1.0 + extent(&fine.nodes));
    let normal = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    for (name, m) in [("fine", fine), ("coarse", coarse)] {
        for (i, p) in m.nodes.iter().enumerate() {
            let d = sub(*p, origin);
            let off = dot3(d, normal);
            if off.abs() > tol {
                return Err(CoarseError::Invalid(format!(
                    "the {name} rest mesh is not flat (node {i} is {off:.3e} off the plane)"
                )));
            }
        }
    }
    let to2 = |p: Vec3| {
        let d = sub(p, origin);
        [dot3(d, e1), dot3(d, e2)]
    };
    let fine2: Vec<[f64; 2]> = fine.nodes.iter().map(|p| to2(*p)).collect();
    let coarse2: Vec<[f64; 2]> = coarse.nodes.iter().map(|p| to2(*p)).collect();
    let (idx, w) = locate(&fine2, &coarse2, &coarse.tris)?;
    Ok((fine2, idx, w))
}

/// A deformed state of one mesh carried to another mesh of the same flat rest shape (mesh
/// sequencing: `init.from` a run on a coarser or finer mesh): each node of `to` takes the
/// linear interpolation of `x_from` in the rest triangle of `from` that holds its rest position
/// (the prolongation of [`CoarseSpace`]; a node outside every triangle of `from`, on a curved
/// rim, takes the nearest triangle's weights, extrapolated). Exact for any affine deformation;
/// for a smooth one the error is `O(h_from^2)` in positions and `O(h_from)` in strains, so the
/// state is a starting point for a solve on `to`, not a converged state there. Errors when a rest
/// mesh is not flat or the two do not lie in one plane.
pub fn transfer_state(from: &Mesh, x_from: &[Vec3], to: &Mesh) -> Result<Vec<Vec3>, CoarseError> {
    if x_from.len() != from.nodes.len() {
        return Err(CoarseError::Invalid(format!(
            "{} positions for a mesh of {} nodes",
            x_from.len(),
            from.nodes.len()
        )));
    }
    let (_, idx, w) = plane_transfer(to, from)?;
    Ok(idx
        .iter()
        .zip(&w)
        .map(|(k, wk)| {
            let mut p = [0.0; 3];
            for a in 0..3 {
                for q in 0..3 {
                    p[q] += wk[a] * x_from[k[a]][q];
                }
            }
            p
        })
        .collect())
}

/// For each fine point, the coarse triangle holding it and the weights; a point outside all
/// triangles takes the one where its smallest weight is largest (nearest, extrapolated). A
/// bucket grid over the coarse triangles' bounding boxes keeps it near-linear.
#[allow(clippy::type_complexity)]
fn locate(
    fine: &[[f64; 2]],
    coarse: &[[f64; 2]],
    tris: &[[usize; 3]],
) -> Result<(Vec<[usize; 3]>, Vec<[f64; 3]>), CoarseError> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in coarse.iter().chain(fine) {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let nb = ((tris.len() as f64).sqrt().ceil() as usize).max(1);
    let size = [(hi[0] - lo[0]).max(1e-300) / nb as f64, (hi[1] - lo[1]).max(1e-300) / nb as f64];
    let cell = |p: [f64; 2], k: usize| (((p[k] - lo[k]) / size[k]).floor().max(0.0) as usize).min(nb - 1);
    let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); nb * nb];
    for (t, tri) in tris.iter().enumerate() {
        let (mut a, mut b) = ([nb; 2], [0usize; 2]);
        for &v in tri {
            for k in 0..2 {
                let c = cell(coarse[v], k);
                a[k] = a[k].min(c);
                b[k] = b[k].max(c);
            }
        }
        for i in a[0]..=b[0] {
            for j in a[1]..=b[1] {
                buckets[i + nb * j].push(t);
            }
        }
    }
    let weights = |p: [f64; 2], t: usize| {
        let tri = tris[t];
        bary(p, coarse[tri[0]], coarse[tri[1]], coarse[tri[2]])
    };
    let mut idx = Vec::with_capacity(fine.len());
    let mut wts = Vec::with_capacity(fine.len());
    for (i, &p) in fine.iter().enumerate() {
        let mut best: Option<(f64, usize, [f64; 3])> = None;
        let consider = |t: usize, best: &mut Option<(f64, usize, [f64; 3])>| {
            if let Some(w) = weights(p, t) {
                let m = w[0].min(w[1]).min(w[2]);
                if best.is_none_or(|b| m > b.0) {
                    *best = Some((m, t, w));
                }
            }
        };
        for &t in &buckets[cell(p, 0) + nb * cell(p, 1)] {
            consider(t, &mut best);
        }
        if best.is_none_or(|b| b.0 < -1e-12) {
            for t in 0..tris.len() {
                consider(t, &mut best);
            }
        }
        let (m, t, w) =
            best.ok_or_else(|| CoarseError::Invalid(format!("fine node {i}: no coarse triangle of positive area")))?;
        if m < -0.5 {
            return Err(CoarseError::Invalid(format!(
                "fine node {i} lies far outside the coarse mesh (weight {m:.3}): not the same outline"
            )));
        }
        idx.push(tris[t]);
        wts.push(w);
    }
    Ok((idx, wts))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_lu_solves() {
        let n = 7;
        let a: Vec<f64> =
            (0..n * n).map(|k| ((k * 37 % 11) as f64 - 5.0) + if k % (n + 1) == 0 { 3.0 } else { 0.0 }).collect();
        let lu = DenseLu::new(a.clone(), n).unwrap();
        let x: Vec<f64> = (0..n).map(|i| i as f64 - 2.5).collect();
        let mut b = vec![0.0; n];
        for i in 0..n {
            for j in 0..n {
                b[i] += a[i + n * j] * x[j];
            }
        }
        lu.solve_in_place(&mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-12, "{i}: {} vs {}", b[i], x[i]);
        }
    }

    /// A state carried between meshes is exact for an affine deformation at every interior node
    /// (and on the rim, where the disc's rim nodes are extrapolated, still affine-exact), both
    /// ways (coarse to fine and fine to coarse); meshes off one plane are refused.
    #[test]
    fn transfer_state_is_exact_for_affine_deformations() {
        let affine =
            |p: &Vec3| [1.7 * p[0] + 0.2 * p[1] + 0.1, -0.3 * p[0] + 0.6 * p[1], 0.4 * p[0] - 0.25 * p[1] + 0.05];
        for (a, b) in [(5, 13), (13, 5), (8, 8)] {
            let (from, to) = (Mesh::disc(a).unwrap(), Mesh::disc(b).unwrap());
            let x: Vec<Vec3> = from.nodes.iter().map(affine).collect();
            let y = transfer_state(&from, &x, &to).unwrap();
            assert_eq!(y.len(), to.nodes.len());
            for (i, (q, p)) in y.iter().zip(&to.nodes).enumerate() {
                let e = affine(p);
                for k in 0..3 {
                    assert!((q[k] - e[k]).abs() < 1e-12, "{a}->{b} node {i}: {q:?} vs {e:?}");
                }
            }
        }
        // a non-affine deformation is interpolated, not reproduced: the error is small, not zero
        let (from, to) = (Mesh::disc(6).unwrap(), Mesh::disc(12).unwrap());
        let bend = |p: &Vec3| [p[0], p[1], 0.3 * p[0] * p[0]];
        let x: Vec<Vec3> = from.nodes.iter().map(bend).collect();
        let y = transfer_state(&from, &x, &to).unwrap();
        let err = y.iter().zip(&to.nodes).map(|(q, p)| (q[2] - bend(p)[2]).abs()).fold(0.0f64, f64::max);
        assert!(err > 1e-4 && err < 0.3 * (1.0f64 / 6.0).powi(2), "{err}");
        // wrong length, and a tilted rest mesh
        assert!(transfer_state(&from, &x[1..], &to).is_err());
        let mut tilted = to.clone();
        for p in tilted.nodes.iter_mut() {
            p[2] = 0.5 * p[0];
        }
        assert!(transfer_state(&from, &x, &tilted).is_err());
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
