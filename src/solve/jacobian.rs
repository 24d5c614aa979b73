//! The linearization of the right-hand side: `J w = dG/dx · w` for
//! `G(x) = v_inf(x) + M(x) F(x) / Ca` (the steady-state residual; `dx/dt = G(x)`).
//!
//! `J w = L w + M(x) (K w) / Ca + (dM/dx · w) F / Ca`, with `L` the imposed velocity gradient
//! and `K = dF/dx` the sparse force Jacobian (membrane and bending):
//! * `K w` is exact: the element forces are differentiated in direction `w` with forward-mode dual
//!   numbers (`crate::model::dual`, `Membrane::add_force_jvp`, `Bending::add_force_jvp`), and costs one
//!   mobility application;
//! * the geometric term `(dM/dx · w) F` is a one-sided difference of the mobility at fixed forces,
//!   `[M(x + eps w) F - M(x) F] / eps`, with `eps = sqrt(macheps) max(1, |x|_inf) / |w|_inf`
//!   (Knoll & Keyes 2004, eq. 11 form). `M(x) F` is cached at the linearization point, so it costs
//!   one more application. Its truncation error is `eps/2 |d2M[w,w] F|`: about 1e-8 relative to the
//!   term for the kernels' smoothness scale `1/kappa ~ l_min` (measured against central
//!   differences in `tests/newton.rs`). With the FMM the tree and operators must stay frozen across
//!   the two applications, so the difference is smooth.
//!
//! So a Jacobian-vector product costs two mobility applications and one dual-number pass over
//! the elements.
//!
//! The central form ([`JvpScratch::central`], for the eigensolver's tight inner solves) differences
//! the forces along with the positions: with `g(s) = M(x + s w) (F + s K w) / Ca`,
//! `g'(0) = M (K w) / Ca + (dM/dx . w) F / Ca`, so `[g(eps) - g(-eps)] / (2 eps)` is both mobility
//! terms at once, in **two** applications (the separate `M (K w)` and a central difference of
//! `M(x) F` took three; [`JvpScratch::central_unfused`] keeps that form as the reference).
//! * Truncation `eps^2/6 |g'''(0)|`, `g''' = d3M[w,w,w] F + 3 d2M[w,w] K w`: the second term is
//!   new, and large for a mesh-scale `w` (`K` is stiff); relative to the product it grows like
//!   `(eps |w|_inf / l_min)^2` (the kernels vary on the node spacing). Round-off `macheps |g| /
//!   eps` now also falls on `M (K w)`. The optimal step balances the two, `eps ~ (macheps |x|
//!   l_min^2)^(1/3) / |w|_inf`: it shrinks like `l_min^(2/3)` on finer meshes.
//! * The step used is `eps = 0.1 macheps^(1/3) max(1, |x|_inf) / |w|_inf` (the unfused form: 1
//!   instead of 0.1). Measured on the default disc's steady states (`lamina steady --eigs 3`,
//!   FMM, `validation/eig-scale`), GMRES iterations / mobility applications of the 25 inner
//!   solves: 20 rings, step 0.1: 957 / 2118, 0.3: 876 / 1890, 1: 890 / 1890, the unfused form
//!   833 / 2601; 40 rings, step 0.1: 1274 / 2770, unfused 1060 / 3306. Eigenvalues the same to
//!   3e-11. So the saving is 16-27%, not the third the count suggests: the fused product is less
//!   linear on rough vectors and GMRES pays for it. 0.1 is below the 20-ring optimum (about 0.3)
//!   because the optimum moves down as `l_min^(2/3)` (to about 0.06-0.1 at 224 rings).
//!   A step scaled by the shortest edge alone (0.3 `l_e`) put round-off on top: 1271 iterations
//!   at 20 rings.
//! * `tests/newton.rs`, deformed 8-ring disc and a node-by-node random `w`: within 1e-9 of the
//!   unfused form and of the exact product, additive and homogeneous in `w` to 1e-9.

use crate::model::system::{Diagnostics, SimError, System};

use crate::Vec3;

/// The fused central difference's step, in units of `macheps^(1/3) max(1, |x|_inf) / |w|_inf`
/// (module docs).
const FUSED_STEP: f64 = 0.1;

/// A linearization point: the state, its forces (already divided by Ca), `M F` and `G`.
#[derive(Clone, Debug)]
pub struct LinPoint {
    pub x: Vec<Vec3>,
    /// `F(x) / Ca`.
    pub force: Vec<Vec3>,
    /// `M(x) F(x) / Ca`.
    pub u: Vec<Vec3>,
    /// `G(x)`.
    pub g: Vec<Vec3>,
    pub diag: Diagnostics,
}

/// Work buffers of [`System::jvp`], and the difference it uses for the geometric term.
#[derive(Default)]
pub struct JvpScratch {
    kw: Vec<Vec3>,
    xe: Vec<Vec3>,
    ue: Vec<Vec3>,
    um: Vec<Vec3>,
    /// Central instead of one-sided difference (module docs).
    pub central: bool,
    /// With `central`: the three-application form (`M (K w)` applied alone, then a central
    /// difference of `M(x) F` at fixed forces) instead of the fused two-application one.
    pub unfused: bool,
    fe: Vec<Vec3>,
    /// Evaluate the geometric term exactly by the direct O(N^2) sum of the kernel's derivative
    /// ([`geometric_direct`]) instead of a difference of mobility applications.
    pub exact: Option<lamina_kernels::KernelSpec>,
    /// With `exact`: the geometric term's 3x3 blocks at the linearization point, stored
    /// ([`GeometricBlocks`]), so that each product is a block sum without kernel evaluations.
    pub blocks: Option<std::sync::Arc<GeometricBlocks>>,
}

/// The geometric term `(dM/dx . w) F` of one linearization point as stored 3x3 blocks: `T_ij =`
/// [`geometric_block`]`(x_i - x_j, F_j)` for every ordered pair `i != j` (the same numbers as
/// [`geometric_direct`] evaluates per product), so that `out_i = sum_j T_ij (w_i - w_j)` costs
/// `18 N^2` flops and no kernel evaluation. Memory `72 N^2` bytes: [`GeometricBlocks::new`]
/// refuses above [`GeometricBlocks::MAX_BYTES`]. For the many products of one eigenvalue solve.
pub struct GeometricBlocks {
    n: usize,
    /// Row `i`: `T_ij` for `j = 0..n` (zero at `j = i`), row-major 3x3.
    t: Vec<[f64; 9]>,
    /// `sum_j T_ij`.
    diag: Vec<[f64; 9]>,
}

impl GeometricBlocks {
    /// The largest storage accepted (256 MiB: about 1900 nodes).
    pub const MAX_BYTES: usize = 256 << 20;

    /// The blocks at positions `x` with forces `f` (`None` above [`Self::MAX_BYTES`]). Threaded
    /// over rows; each block depends only on its pair, so the result is thread-count independent.
    pub fn new(k: &lamina_kernels::KernelSpec, x: &[Vec3], f: &[Vec3]) -> Option<GeometricBlocks> {
        use rayon::prelude::*;
        let n = x.len();
        if n.checked_mul(n)?.checked_mul(72)? > Self::MAX_BYTES {
            return None;
        }
        let mut t = vec![[0.0; 9]; n * n];
        let mut diag = vec![[0.0; 9]; n];
        t.par_chunks_mut(n.max(1)).zip(diag.par_iter_mut()).enumerate().for_each(|(i, (row, dg))| {
            for j in 0..n {
                if j == i {
                    continue;
                }
                let d = [x[i][0] - x[j][0], x[i][1] - x[j][1], x[i][2] - x[j][2]];
                if d[0] == 0.0 && d[1] == 0.0 && d[2] == 0.0 {
                    continue;
                }
                let b = geometric_block(k, d, f[j]);
                for q in 0..3 {
                    for c in 0..3 {
                        row[j][3 * q + c] = b[q][c];
                        dg[3 * q + c] += b[q][c];
                    }
                }
            }
        });
        Some(GeometricBlocks { n, t, diag })
    }

    /// `out = (dM/dx . w) F` (see the type's docs).
    pub fn apply(&self, w: &[Vec3], out: &mut [Vec3]) {
        use rayon::prelude::*;
        let n = self.n;
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            let dg = &self.diag[i];
            let wi = w[i];
            let mut acc = [0.0; 3];
            for q in 0..3 {
                acc[q] = dg[3 * q] * wi[0] + dg[3 * q + 1] * wi[1] + dg[3 * q + 2] * wi[2];
            }
            let row = &self.t[i * n..(i + 1) * n];
            for (tb, wj) in row.iter().zip(w) {
                for q in 0..3 {
                    acc[q] -= tb[3 * q] * wj[0] + tb[3 * q + 1] * wj[1] + tb[3 * q + 2] * wj[2];
                }
            }
            *o = acc;
        });
    }
}

impl JvpScratch {
    /// Central differences for the geometric term: truncation `eps^2/6 |d3M| ~ 1e-11` relative
    /// with `eps = macheps^(1/3)`, so the product is linear in `w` to about that level. Needed
    /// where many products are combined with large coefficients (tight inner solves of the
    /// eigensolver); the one-sided default (`~1e-8`) is enough for inexact Newton.
    pub fn central() -> JvpScratch {
        JvpScratch { central: true, ..Default::default() }
    }

    /// The central difference in its three-application form (the reference of the fused one).
    pub fn central_unfused() -> JvpScratch {
        JvpScratch { central: true, unfused: true, ..Default::default() }
    }

    /// Mobility applications per product: one for `M (K w)`, plus one (one-sided, `M(x) F`
    /// cached) or two (central) for the geometric term's difference, none for the exact sum.
    pub fn mobility_applications(&self) -> usize {
        if self.exact.is_some() {
            1
        } else if self.central {
            if self.unfused {
                3
            } else {
                2
            }
        } else {
            2
        }
    }

    /// The geometric term by the exact direct sum of [`geometric_direct`]: the product is then
    /// linear in `w` to round-off, which the eigensolver's tight inner solves need.
    pub fn exact(kernel: lamina_kernels::KernelSpec) -> JvpScratch {
        JvpScratch { exact: Some(kernel), ..Default::default() }
    }
}

/// `(a, b)` of `G(d) = a I + b d d^T` at squared distance `r2 > 0`.
#[inline]
fn kernel_coefficients(k: &lamina_kernels::KernelSpec, r2: f64) -> (f64, f64) {
    use lamina_kernels::KernelSpec as K;
    match *k {
        K::Oseen => {
            let inv = 1.0 / r2.sqrt();
            let a = inv / (8.0 * std::f64::consts::PI);
            (a, a / r2)
        }
        K::Regularized { kappa } => lamina_kernels::Regularized::new(kappa).coefficients(r2),
        K::Brinkman { alpha, self_kappa } => lamina_kernels::Brinkman::new(alpha, self_kappa).coefficients(r2),
    }
}

/// `(b, a', b')` of `G(d) = a I + b d d^T` at `q = r^2 > 0`, the derivatives in `q`: closed form
/// for Oseen (`a' = -a/(2q)`, `b' = -3b/(2q)`) and the regularized Stokeslet
/// ([`lamina_kernels::Regularized::dyadic_and_derivatives`], one `erf` and one `exp`); for the
/// Brinkmanlet a central difference of its coefficient functions with relative step 1e-5
/// (truncation ~1e-10, round-off ~1e-11 relative). Fixed numbers per pair either way, so the
/// geometric term is exactly linear in the displacement.
#[inline]
fn kernel_derivatives(k: &lamina_kernels::KernelSpec, q: f64) -> (f64, f64, f64) {
    use lamina_kernels::KernelSpec as K;
    match *k {
        K::Oseen => {
            let inv_r = 1.0 / q.sqrt();
            let a = inv_r / (8.0 * std::f64::consts::PI);
            let b = a / q;
            (b, -0.5 * a / q, -1.5 * b / q)
        }
        K::Regularized { kappa } => lamina_kernels::Regularized { kappa }.dyadic_and_derivatives(q),
        K::Brinkman { .. } => {
            const H: f64 = 1e-5;
            let (_, b) = kernel_coefficients(k, q);
            let (ap, bp) = kernel_coefficients(k, q * (1.0 + H));
            let (am, bm) = kernel_coefficients(k, q * (1.0 - H));
            let inv = 1.0 / (2.0 * H * q);
            (b, (ap - am) * inv, (bp - bm) * inv)
        }
    }
}

/// The 3x3 block `T` of the geometric term for one pair: `dG(d)[delta] f = T delta`, with
/// `G(d) = a(r^2) I + b(r^2) d d^T`, `d = x_i - x_j`, `delta = w_i - w_j`, `f = F_j`:
///
/// `T = 2 [a' f + b' d (d.f)] d^T + b [(d.f) I + d f^T]`,
///
/// `a'`, `b'` the derivatives in `r^2` (`kernel_derivatives`). `d` must be nonzero.
pub fn geometric_block(k: &lamina_kernels::KernelSpec, d: Vec3, f: Vec3) -> [[f64; 3]; 3] {
    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let (b, da, db) = kernel_derivatives(k, r2);
    let df = d[0] * f[0] + d[1] * f[1] + d[2] * f[2];
    let mut t = [[0.0; 3]; 3];
    for q in 0..3 {
        let u = 2.0 * (da * f[q] + db * d[q] * df);
        for c in 0..3 {
            t[q][c] = u * d[c] + b * d[q] * f[c] + if q == c { b * df } else { 0.0 };
        }
    }
    t
}

/// `out = (dM/dx · w) f` by the direct sum over pairs (the self term is constant and drops
/// out): per pair `T delta = 2 [a' f + b' d (d.f)] (d.delta) + b [(d.f) delta + d (f.delta)]`
/// ([`geometric_block`] applied without forming it). O(N^2) with one `kernel_derivatives`
/// per pair, threaded over targets (each sums its sources in order: thread-count independent).
pub fn geometric_direct(k: &lamina_kernels::KernelSpec, x: &[Vec3], w: &[Vec3], f: &[Vec3], out: &mut [Vec3]) {
    use lamina_kernels::KernelSpec as K;
    match *k {
        K::Regularized { kappa } => {
            let r = lamina_kernels::Regularized { kappa };
            geometric_sum(x, w, f, out, |q| r.dyadic_and_derivatives(q))
        }
        _ => geometric_sum(x, w, f, out, |q| kernel_derivatives(k, q)),
    }
}

fn geometric_sum<D: Fn(f64) -> (f64, f64, f64) + Sync>(
    x: &[Vec3],
    w: &[Vec3],
    f: &[Vec3],
    out: &mut [Vec3],
    derivs: D,
) {
    use rayon::prelude::*;
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let mut acc = [0.0; 3];
        let (xi, wi) = (x[i], w[i]);
        for j in 0..x.len() {
            if j == i {
                continue;
            }
            let d = [xi[0] - x[j][0], xi[1] - x[j][1], xi[2] - x[j][2]];
            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            if r2 == 0.0 {
                continue;
            }
            let dl = [wi[0] - w[j][0], wi[1] - w[j][1], wi[2] - w[j][2]];
            let fj = f[j];
            let (b, da, db) = derivs(r2);
            let df = d[0] * fj[0] + d[1] * fj[1] + d[2] * fj[2];
            let dd = d[0] * dl[0] + d[1] * dl[1] + d[2] * dl[2];
            let fd = fj[0] * dl[0] + fj[1] * dl[1] + fj[2] * dl[2];
            let (u, bdf, bfd) = (2.0 * dd, b * df, b * fd);
            let dbdf = db * df;
            for q in 0..3 {
                acc[q] += u * (da * fj[q] + dbdf * d[q]) + bdf * dl[q] + bfd * d[q];
            }
        }
        *o = acc;
    });
}

impl System {
    /// Evaluate `G` at `x` and keep what the Jacobian needs.
    pub fn linearize(&mut self, x: &[Vec3]) -> Result<LinPoint, SimError> {
        let mut g = vec![[0.0; 3]; x.len()];
        let diag = self.velocity(x, &mut g)?;
        let force = self.force().to_vec();
        let mut u = g.clone();
        for (ui, xi) in u.iter_mut().zip(x) {
            let v = self.flow().velocity(*xi);
            for k in 0..3 {
                ui[k] -= v[k];
            }
        }
        Ok(LinPoint { x: x.to_vec(), force, u, g, diag })
    }

    /// `out = K w / Ca` (exact; `K = dF/dx` of membrane and bending).
    pub fn force_jvp(&self, x: &[Vec3], w: &[Vec3], out: &mut [Vec3]) {
        out.iter_mut().for_each(|o| *o = [0.0; 3]);
        self.membrane().add_force_jvp(x, w, out);
        if self.k_b() != 0.0 {
            self.bending().add_force_jvp(x, w, out);
        }
        let s = self.inv_ca();
        for o in out.iter_mut() {
            for v in o.iter_mut() {
                *v *= s;
            }
        }
    }

    /// `out = J w` at the linearization point `lp` (see the module docs).
    pub fn jvp(&mut self, lp: &LinPoint, w: &[Vec3], out: &mut [Vec3], s: &mut JvpScratch) -> Result<(), SimError> {
        let n = lp.x.len();
        s.kw.resize(n, [0.0; 3]);
        s.xe.resize(n, [0.0; 3]);
        s.ue.resize(n, [0.0; 3]);
        let wmax = w.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        if wmax == 0.0 {
            out.iter_mut().for_each(|o| *o = [0.0; 3]);
            return Ok(());
        }
        self.force_jvp(&lp.x, w, &mut s.kw);
        if s.central && !s.unfused && s.exact.is_none() {
            return self.jvp_central_fused(lp, w, out, s, wmax);
        }
        // M (K w) / Ca
        self.mobility_mut().apply(&lp.x, &s.kw, out)?;
        if let Some(k) = s.exact {
            match &s.blocks {
                Some(b) if b.n == n => b.apply(w, &mut s.ue),
                _ => geometric_direct(&k, &lp.x, w, &lp.force, &mut s.ue),
            }
            let ue = &s.ue;
            return add_gradient_checked(self.flow().gradient(), w, out, true, |i, q| ue[i][q]);
        }
        // (dM/dx . w) F / Ca by a difference at fixed forces
        let xmax = lp.x.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        let eps = if s.central { f64::EPSILON.cbrt() } else { f64::EPSILON.sqrt() } * xmax / wmax;
        for i in 0..n {
            for k in 0..3 {
                s.xe[i][k] = lp.x[i][k] + eps * w[i][k];
            }
        }
        // the FMM keeps its tree and operators across the difference (a rebuild would put a jump
        // of the size of the tolerance into it)
        self.mobility_mut().set_frozen(true);
        let r1 = self.mobility_mut().apply(&s.xe, &lp.force, &mut s.ue);
        if let Err(e) = r1 {
            self.mobility_mut().set_frozen(false);
            return Err(e.into());
        }
        if s.central {
            s.um.resize(n, [0.0; 3]);
            for i in 0..n {
                for k in 0..3 {
                    s.xe[i][k] = lp.x[i][k] - eps * w[i][k];
                }
            }
            let r2 = self.mobility_mut().apply(&s.xe, &lp.force, &mut s.um);
            if let Err(e) = r2 {
                self.mobility_mut().set_frozen(false);
                return Err(e.into());
            }
        }
        self.mobility_mut().set_frozen(false);
        let inv = 1.0 / eps;
        let (ue, um, central) = (&s.ue, &s.um, s.central);
        add_gradient_checked(self.flow().gradient(), w, out, true, |i, k| {
            if central {
                0.5 * (ue[i][k] - um[i][k]) * inv
            } else {
                (ue[i][k] - lp.u[i][k]) * inv
            }
        })
    }

    /// The fused central form (module docs): `out = [g(eps) - g(-eps)] / (2 eps) + L w` with
    /// `g(s) = M(x + s w) (F + s K w) / Ca`, two applications of the frozen mobility. `s.kw`
    /// holds `K w / Ca`.
    fn jvp_central_fused(
        &mut self,
        lp: &LinPoint,
        w: &[Vec3],
        out: &mut [Vec3],
        s: &mut JvpScratch,
        wmax: f64,
    ) -> Result<(), SimError> {
        let n = lp.x.len();
        s.um.resize(n, [0.0; 3]);
        s.fe.resize(n, [0.0; 3]);
        let xmax = lp.x.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        let eps = f64::EPSILON.cbrt() * FUSED_STEP * xmax / wmax;
        self.mobility_mut().set_frozen(true);
        for (sign, plus) in [(1.0, true), (-1.0, false)] {
            for i in 0..n {
                for k in 0..3 {
                    s.xe[i][k] = lp.x[i][k] + sign * eps * w[i][k];
                    s.fe[i][k] = lp.force[i][k] + sign * eps * s.kw[i][k];
                }
            }
            let dst = if plus { &mut s.ue } else { &mut s.um };
            if let Err(e) = self.mobility_mut().apply(&s.xe, &s.fe, dst) {
                self.mobility_mut().set_frozen(false);
                return Err(e.into());
            }
        }
        self.mobility_mut().set_frozen(false);
        let half_inv = 0.5 / eps;
        let (ue, um) = (&s.ue, &s.um);
        add_gradient_checked(self.flow().gradient(), w, out, false, |i, k| (ue[i][k] - um[i][k]) * half_inv)
    }
}

/// The tail of every product form: `out_ik (+)= term(i, k) + (L w_i)_k` (added to `out` where
/// `add`, else written), each node's result checked finite.
fn add_gradient_checked(
    l: crate::Mat3,
    w: &[Vec3],
    out: &mut [Vec3],
    add: bool,
    term: impl Fn(usize, usize) -> f64,
) -> Result<(), SimError> {
    for i in 0..out.len() {
        for k in 0..3 {
            let lw = l[k][0] * w[i][0] + l[k][1] * w[i][1] + l[k][2] * w[i][2];
            if add {
                out[i][k] += term(i, k) + lw;
            } else {
                out[i][k] = term(i, k) + lw;
            }
        }
        if !out[i].iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFinite { what: "Jacobian-vector product", node: i });
        }
    }
    Ok(())
}
