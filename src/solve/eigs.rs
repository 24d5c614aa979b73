//! Linear stability: the rightmost eigenvalues of the Jacobian at a steady state.
//!
//! # Method
//! Shift-invert Arnoldi (Saad, *Numerical Methods for Large Eigenvalue Problems*, 2nd ed., 4.3
//! and 8.3): the eigenvalues `mu` of `S = (J_c - sigma I)^-1` largest in modulus are the
//! eigenvalues `lambda = sigma + 1/mu` of `J_c` nearest the shift `sigma`. With `sigma` a little
//! to the right of the imaginary axis those are the rightmost ones: the spectrum of `J` reaches
//! from `O(1)` down to `-m0 k_b l^-4 / Ca`, and only a few modes sit near the axis. Each
//! application of `S` is one GMRES solve with the preconditioner of [`super::precond`] (shift
//! `a = sigma`), to a relative tolerance of 1e-10. The Hessenberg matrix's eigenpairs come from
//! faer's dense eigensolver; the Arnoldi process is restarted explicitly from the combination of
//! the wanted Ritz vectors until their residuals `|h_{m+1,m} y_m|` fall below `tol |mu|`.
//!
//! # The shape subspace
//! Rigid translations decouple (`G(x + c) = G(x) + L c`): they carry the eigenvalues of the flow
//! gradient `L` (`+1` along the extension axis of planar flow: the stagnation point is unstable
//! for the sheet's *position*, not its shape). The stability of a shape is that of `J` on the
//! quotient by translations, `J_c = P_c J P_c` on mean-free displacement fields (`P_c` removes the
//! per-component mean), which is what is computed. A remaining neutral mode of a continuous
//! symmetry (rotation about `z` in biaxial flow) shows as an eigenvalue near 0 whose eigenvector
//! is the generator; it is flagged [`Eig::neutral`] and not counted as unstable.
//!
//! # Stability
//! [`Verdict`] is the one definition of a stable state (used by `lamina steady` and
//! `lamina continue`): no unstable eigenvalue among the rightmost, leaving out neutral modes and
//! the disc's mesh-made material-rotation mode, which is reported apart.

use super::jacobian::{JvpScratch, LinPoint};
use super::krylov::{axpy, dot, gmres, norm, GmresOpts, LinOp, Precond};
use super::precond::SparseLuPrecond;
use crate::model::system::{SimError, System};
use crate::Vec3;

/// One eigenvalue.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Eig {
    pub re: f64,
    pub im: f64,
    /// Residual estimate relative to `|mu|`.
    pub residual: f64,
    /// The eigenvector is (to 1e-3) the generator of a continuous symmetry (not counted).
    pub neutral: bool,
    /// `residual <= tol` (unconverged values are estimates only).
    pub converged: bool,
    /// The share of the eigenvector's squared norm in its z components (real and imaginary
    /// parts): 1 for an out-of-plane mode of a sheet in the x-y plane, 0 for an in-plane one
    /// (on a flat sheet the two subspaces are invariant and the share is 0 or 1 to round-off).
    pub out_of_plane: f64,
    /// `|cos|` of the angle between the eigenvector (complex: the largest over its span) and
    /// [`EigOptions::material_rotation`] (0 without one): near 1 for the disc's near-neutral
    /// material-rotation mode ([`crate::run::steady::Prepared::material_rotation_generator`]).
    pub material_rotation: f64,
    /// The eigenvector's real part (mean-free, unit 2-norm; flat `3N`), e.g. the direction of
    /// a new branch at a branch point ([`super::continuation`]). Not serialized.
    #[serde(skip)]
    pub vector: Vec<f64>,
}

/// Settings.
#[derive(Clone, Debug)]
pub struct EigOptions {
    pub count: usize,
    pub sigma: f64,
    /// Krylov dimension per restart.
    pub krylov: usize,
    pub restarts: usize,
    pub tol: f64,
    pub m0: f64,
    /// The kernel, for the exact (direct-sum) geometric term of the Jacobian; `None`: central
    /// differences of the mobility (any backend, linear only to ~1e-11).
    pub kernel: Option<lamina_kernels::KernelSpec>,
    /// The material-rotation generator (mean-free, unit length), to measure each eigenvector's
    /// overlap with it ([`Eig::material_rotation`]).
    pub material_rotation: Option<Vec<f64>>,
    /// Restrict to in-plane displacements (z components zero). Valid only at a flat state
    /// (every node at z = 0): there the mirror symmetry `z -> -z` makes the in-plane and the
    /// out-of-plane displacements invariant subspaces of `J`, so the spectrum splits into the two.
    /// Used to follow an in-plane branch point (the rectangle's mirror-breaking pitchfork) when
    /// out-of-plane modes crowd the rightmost eigenvalues; the out-of-plane ones are then not
    /// computed (nor counted).
    pub in_plane: bool,
    /// The preconditioner's coarse-mesh correction ([`super::coarse`]), if any.
    pub coarse: Option<std::sync::Arc<super::coarse::CoarseSpace>>,
}

impl Default for EigOptions {
    fn default() -> Self {
        EigOptions {
            count: 6,
            sigma: 0.05,
            krylov: 40,
            restarts: 6,
            tol: 1e-8,
            m0: 1.0,
            kernel: None,
            material_rotation: None,
            in_plane: false,
            coarse: None,
        }
    }
}

/// What the eigensolver did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct EigStats {
    pub solves: usize,
    pub gmres_iterations: usize,
    pub mobility_applications: usize,
    pub converged: bool,
}

/// Remove the per-component mean of a flat field.
pub fn project_mean_free(v: &mut [f64]) {
    let n = v.len() / 3;
    if n == 0 {
        return;
    }
    for k in 0..3 {
        let mut m = 0.0;
        for i in 0..n {
            m += v[3 * i + k];
        }
        m /= n as f64;
        for i in 0..n {
            v[3 * i + k] -= m;
        }
    }
}

/// `sigma I - J_c` (mean-free in, mean-free out).
struct Shifted<'a> {
    sys: &'a mut System,
    lp: &'a LinPoint,
    sigma: f64,
    scratch: JvpScratch,
    w: Vec<Vec3>,
    jw: Vec<Vec3>,
    apps: usize,
}

impl LinOp for Shifted<'_> {
    fn dim(&self) -> usize {
        3 * self.lp.x.len()
    }
    fn apply(&mut self, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        self.w.as_flattened_mut().copy_from_slice(x);
        project_mean_free(self.w.as_flattened_mut());
        self.sys.jvp(self.lp, &self.w, &mut self.jw, &mut self.scratch)?;
        self.apps += 3;
        let jw = self.jw.as_flattened();
        let wf = self.w.as_flattened();
        for i in 0..y.len() {
            y[i] = self.sigma * wf[i] - jw[i];
        }
        project_mean_free(y);
        Ok(())
    }
}

/// The preconditioner followed by the mean-free projection (and, in-plane, the removal of the z
/// components).
struct Projected(SparseLuPrecond, bool);
impl Precond for Projected {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
        self.0.solve_in_place(z);
        project_mean_free(z);
        if self.1 {
            zero_z(z);
        }
    }
}

/// Set the z components of a flat `3N` field to zero.
fn zero_z(v: &mut [f64]) {
    v.iter_mut().skip(2).step_by(3).for_each(|q| *q = 0.0);
}

/// The rightmost eigenvalues of `J_c` at the linearization point `lp` (sorted by real part,
/// largest first), and the generator `t` of a continuous symmetry, if any, to flag neutral modes.
pub fn rightmost_eigenvalues(
    sys: &mut System,
    lp: &LinPoint,
    symmetry: Option<&[f64]>,
    opts: &EigOptions,
) -> Result<(Vec<Eig>, EigStats), SimError> {
    let n3 = 3 * lp.x.len();
    let pc = SparseLuPrecond::new(sys, &lp.x, opts.m0, opts.sigma)
        .map(|pc| pc.with_coarse(opts.coarse.as_ref(), sys, &lp.x, opts.sigma, true))
        .map_err(|e| SimError::Mesh(crate::model::mesh::MeshError::Invalid(e.to_string())))?;
    if opts.in_plane && lp.x.iter().any(|q| q[2] != 0.0) {
        return Err(SimError::Mesh(crate::model::mesh::MeshError::Invalid(
            "in-plane eigenvalues need a flat state (every node at z = 0)".into(),
        )));
    }
    let mut pc = Projected(pc, opts.in_plane);
    let mut op = Shifted {
        sys,
        lp,
        sigma: opts.sigma,
        scratch: match opts.kernel {
            Some(k) => JvpScratch::exact(k),
            None => JvpScratch::central(),
        },
        w: vec![[0.0; 3]; lp.x.len()],
        jw: vec![[0.0; 3]; lp.x.len()],
        apps: 0,
    };
    let mut stats = EigStats::default();
    let m = opts.krylov.max(opts.count + 5).min(n3.saturating_sub(4).max(2));
    let want = opts.count.min(m - 1).max(1);
    // deterministic start vector
    let mut v0: Vec<f64> = (0..n3).map(|i| ((i as f64 * 0.7548776662466927).fract() - 0.5) + 0.1).collect();
    project_mean_free(&mut v0);
    if opts.in_plane {
        zero_z(&mut v0);
    }
    let gopts = GmresOpts { restart: 100, max_iter: 1500, rtol: 1e-10, atol: 0.0 };
    // inner solves count as good to this relative residual (the floor of round-off times the
    // stiff operator's norm is about 1e-10)
    const SOLVE_OK: f64 = 1e-7;
    let mut best: Vec<Eig> = Vec::new();
    for _restart in 0..=opts.restarts {
        let s0 = norm(&v0);
        let mut v: Vec<Vec<f64>> = vec![v0.iter().map(|x| x / s0).collect()];
        let mut h = vec![vec![0.0; m]; m + 1];
        let mut k_used = m;
        let mut hmax = 0.0f64;
        let mut inaccurate = false;
        for j in 0..m {
            // w = S v_j = -(sigma - J_c)^-1 v_j
            let mut w = vec![0.0; n3];
            let st = gmres(&mut op, &mut pc, &v[j], &mut w, &gopts)?;
            stats.solves += 1;
            stats.gmres_iterations += st.iters;
            if st.rel_res.is_nan() || st.rel_res > SOLVE_OK {
                // an inaccurate solve would put its error into the basis: stop here, and do not
                // trust residual estimates of this basis
                inaccurate = true;
                k_used = j;
                break;
            }
            w.iter_mut().for_each(|x| *x = -*x);
            if opts.in_plane {
                zero_z(&mut w);
            }
            for _pass in 0..2 {
                for i in 0..=j {
                    let c = dot(&w, &v[i]);
                    h[i][j] += c;
                    axpy(-c, &v[i], &mut w);
                }
            }
            let hn = norm(&w);
            h[j + 1][j] = hn;
            hmax = hmax.max(hn).max((0..=j).fold(0.0f64, |m, i| m.max(h[i][j].abs())));
            // the Krylov space is invariant to the accuracy of the inner solves: continuing
            // would orthogonalize solve errors into the basis
            if hn <= (1e3 * st.rel_res).max(1e-8) * hmax {
                k_used = j + 1;
                break;
            }
            v.push(w.iter().map(|x| x / hn).collect());
            // early exit: the wanted Ritz values of the leading (j+1) x (j+1) Hessenberg
            // block already meet the tolerance (checked every 4 steps; same test as below)
            let kk = j + 1;
            if kk < m && kk >= (want + 4).max(12) && kk % 4 == 0 && ritz_converged(&h, kk, want, opts.tol, opts.sigma) {
                k_used = kk;
                break;
            }
        }
        let k = k_used;
        if k == 0 {
            return Err(SimError::Mesh(crate::model::mesh::MeshError::Invalid(
                "eigenvalues: the first shift-invert solve did not converge".into(),
            )));
        }
        let hm = faer::Mat::<f64>::from_fn(k, k, |i, j| h[i][j]);
        let evd = hm
            .eigen()
            .map_err(|e| SimError::Mesh(crate::model::mesh::MeshError::Invalid(format!("Hessenberg eigen: {e:?}"))))?;
        let s = evd.S();
        let u = evd.U();
        let pairs = wanted_order(&(0..k).map(|i| (s[i].re, s[i].im)).collect::<Vec<_>>(), opts.sigma);
        let hk1 = h[k][k - 1];
        let mut eigs = Vec::new();
        let mut all_conv = true;
        let mut restart_vec = vec![0.0; n3];
        for &i in pairs.iter().take(want) {
            let mu = s[i];
            let amu = mu.re.hypot(mu.im);
            let ynorm: f64 = (0..k).map(|r| u[(r, i)].re.powi(2) + u[(r, i)].im.powi(2)).sum::<f64>().sqrt();
            let last = u[(k - 1, i)];
            let resid = hk1 * last.re.hypot(last.im) / ynorm.max(1e-300) / amu.max(1e-300);
            let resid = if inaccurate && k < 2 { f64::INFINITY } else { resid };
            if resid > opts.tol {
                all_conv = false;
            }
            // lambda = sigma + 1/mu
            let d = mu.re * mu.re + mu.im * mu.im;
            let lre = opts.sigma + mu.re / d;
            let lim = -mu.im / d;
            // Ritz vector (real part) for the restart and the neutrality test
            let mut xr = vec![0.0; n3];
            for r in 0..k {
                axpy(u[(r, i)].re, &v[r], &mut xr);
            }
            let mut neutral = false;
            if let Some(t) = symmetry {
                let mut tt = t.to_vec();
                project_mean_free(&mut tt);
                let nt = norm(&tt);
                let nx = norm(&xr);
                if nt > 0.0 && nx > 0.0 && lim == 0.0 {
                    neutral = (dot(&tt, &xr) / (nt * nx)).abs() > 1.0 - 1e-3 && lre.abs() < 1e-4;
                }
            }
            let nx = norm(&xr).max(1e-300);
            axpy(1.0 / nx, &xr, &mut restart_vec);
            let mut xi = vec![0.0; n3];
            for r in 0..k {
                axpy(u[(r, i)].im, &v[r], &mut xi);
            }
            let (mut zz, mut all) = (0.0, 0.0);
            for q in 0..n3 {
                let a2 = xr[q] * xr[q] + xi[q] * xi[q];
                all += a2;
                if q % 3 == 2 {
                    zz += a2;
                }
            }
            let out_of_plane = if all > 0.0 { zz / all } else { 0.0 };
            let material_rotation = match &opts.material_rotation {
                Some(g) if all > 0.0 => {
                    let gn = norm(g);
                    let (cr, ci) = (dot(&xr, g), dot(&xi, g));
                    if gn > 0.0 {
                        (cr * cr + ci * ci).sqrt() / (all.sqrt() * gn)
                    } else {
                        0.0
                    }
                }
                _ => 0.0,
            };
            eigs.push(Eig {
                re: lre,
                im: lim,
                residual: resid,
                neutral,
                converged: resid <= opts.tol,
                out_of_plane,
                material_rotation,
                vector: {
                    let mut v = xr;
                    project_mean_free(&mut v);
                    let nv = norm(&v);
                    if nv > 0.0 {
                        v.iter_mut().for_each(|q| *q /= nv);
                    }
                    v
                },
            });
        }
        eigs.sort_by(|a, b| b.re.partial_cmp(&a.re).unwrap_or(std::cmp::Ordering::Equal));
        best = eigs;
        if all_conv {
            stats.converged = true;
            break;
        }
        project_mean_free(&mut restart_vec);
        if norm(&restart_vec) == 0.0 {
            break;
        }
        v0 = restart_vec;
    }
    stats.mobility_applications = op.apps;
    Ok((best, stats))
}

/// The indices of the Ritz values `mu` of `S = (J_c - sigma I)^-1` in the order wanted: first
/// those with `Re lambda > 0` (`lambda = sigma + 1/mu`; the Cayley transform
/// `(lambda + sigma) / (lambda - sigma) = 1 + 2 sigma mu` exceeds 1 in modulus), then the rest;
/// within each group by `|mu|`, largest first (nearest `sigma`, the shift-invert order). Ranking
/// by `|mu|` alone is by the distance to `sigma`: it put `-0.49` before `+0.80` on a coarse
/// rectangle, so an unstable pair was missed with 3 wanted. Ranking by the Cayley modulus alone
/// puts far-left eigenvalues (`-75`, modulus near 1) before near-axis stable ones. The Krylov
/// space is the same for every order (`C = I + 2 sigma S`); only the selection changes.
fn wanted_order(mu: &[(f64, f64)], sigma: f64) -> Vec<usize> {
    let unstable = |i: usize| (1.0 + 2.0 * sigma * mu[i].0).hypot(2.0 * sigma * mu[i].1) > 1.0;
    let modulus = |i: usize| mu[i].0.hypot(mu[i].1);
    let mut idx: Vec<usize> = (0..mu.len()).collect();
    idx.sort_by(|&a, &b| {
        unstable(b).cmp(&unstable(a)).then(modulus(b).partial_cmp(&modulus(a)).unwrap_or(std::cmp::Ordering::Equal))
    });
    idx
}

/// Whether the `want` Ritz values of largest modulus of the leading `k x k` block of the
/// Hessenberg matrix `h` (with `h[k][k-1]` the next subdiagonal entry) have residual estimates
/// `|h_{k+1,k} y_k| / |y| / |mu|` at most `tol`.
fn ritz_converged(h: &[Vec<f64>], k: usize, want: usize, tol: f64, sigma: f64) -> bool {
    let hm = faer::Mat::<f64>::from_fn(k, k, |i, j| h[i][j]);
    let Ok(evd) = hm.eigen() else { return false };
    let s = evd.S();
    let u = evd.U();
    let pairs = wanted_order(&(0..k).map(|i| (s[i].re, s[i].im)).collect::<Vec<_>>(), sigma);
    let hk1 = h[k][k - 1];
    pairs.iter().take(want).all(|&i| {
        let amu = s[i].re.hypot(s[i].im);
        let ynorm: f64 = (0..k).map(|r| u[(r, i)].re.powi(2) + u[(r, i)].im.powi(2)).sum::<f64>().sqrt();
        let last = u[(k - 1, i)];
        hk1 * last.re.hypot(last.im) / ynorm.max(1e-300) / amu.max(1e-300) <= tol
    })
}

/// The overlap [`Eig::material_rotation`] (`|cos|` of the angle between the eigenvector and the
/// material-rotation generator) at or above which an eigenpair is the disc's material-rotation
/// mode. The mode itself has an overlap near 1 (0.99 and more on the default disc); the shape
/// modes near it in the spectrum below 0.1, so the threshold of 0.5 separates them with room
/// on either side (an eigenvector cannot overlap two orthogonal directions by more than
/// `1/sqrt 2` each).
pub const ROTATION_OVERLAP: f64 = 0.5;

impl Eig {
    /// This eigenpair is the material-rotation mode ([`ROTATION_OVERLAP`]).
    pub fn is_rotation_mode(&self) -> bool {
        self.material_rotation >= ROTATION_OVERLAP
    }

    /// Unstable in the sense of [`Verdict`]: positive real part, not the neutral mode of a
    /// continuous symmetry of the flow, not the material-rotation mode.
    pub fn is_unstable(&self) -> bool {
        self.re > 0.0 && !self.neutral && !self.is_rotation_mode()
    }
}

/// The material-rotation mode of a spectrum, reported apart from the stability verdict.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct RotationMode {
    /// Its index in the spectrum (sorted by real part, largest first).
    pub index: usize,
    pub re: f64,
    pub im: f64,
    /// [`Eig::material_rotation`].
    pub overlap: f64,
}

/// The stability verdict of a steady state: the one definition that `lamina steady --eigs` and
/// `lamina continue` (every point's `unstable`) print and write.
///
/// **Unstable** eigenvalues are those of the computed rightmost ones with a positive real part,
/// except
/// - the neutral mode of a continuous symmetry of the flow ([`Eig::neutral`]: the rotation about
///   `z` of biaxial and uniaxial flow, whose generator is known), and
/// - the disc's **material-rotation mode** ([`Eig::is_rotation_mode`]: overlap at least
///   [`ROTATION_OVERLAP`] with the generator of
///   [`crate::run::steady::Prepared::material_rotation_generator`], the rotation of the material
///   labels under an unchanged shape). The continuum model has it exactly neutral; the paper's
///   mesh keeps only the 90-degree rotations, so the discrete mode has a small eigenvalue of
///   either sign (+5.7e-3 on the default disc), a mesh artefact and not a change of shape
///   (validation/near-neutral-mode). It is reported apart, in [`Verdict::rotation_mode`].
///
/// Out-of-plane modes count (buckling). The state is **stable** when none is unstable. Rigid
/// translations are not in the spectrum at all (the shape subspace, module docs).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Verdict {
    pub stable: bool,
    /// The number of unstable eigenvalues (complex pairs count twice).
    pub unstable: usize,
    /// Of those, the ones whose eigenvector lies mostly in the x-y plane (`out_of_plane < 0.5`).
    pub unstable_in_plane: usize,
    /// The material-rotation mode, when one is among the computed eigenvalues (the one of
    /// largest overlap).
    pub rotation_mode: Option<RotationMode>,
}

impl Verdict {
    /// The verdict of the rightmost eigenvalues `eigs` (see the type's docs).
    pub fn of(eigs: &[Eig]) -> Verdict {
        let unstable = eigs.iter().filter(|e| e.is_unstable()).count();
        let unstable_in_plane = eigs.iter().filter(|e| e.is_unstable() && e.out_of_plane < 0.5).count();
        let rotation_mode = eigs
            .iter()
            .enumerate()
            .filter(|(_, e)| e.is_rotation_mode())
            .max_by(|a, b| a.1.material_rotation.total_cmp(&b.1.material_rotation).then(b.0.cmp(&a.0)))
            .map(|(index, e)| RotationMode { index, re: e.re, im: e.im, overlap: e.material_rotation });
        Verdict { stable: unstable == 0, unstable, unstable_in_plane, rotation_mode }
    }

    /// One line for people: `stable` or `unstable (N unstable eigenvalues)`, then the rotation
    /// mode, when there is one.
    pub fn describe(&self) -> String {
        let mut s = if self.stable {
            "stable".to_string()
        } else {
            format!("unstable ({} unstable eigenvalue{})", self.unstable, if self.unstable == 1 { "" } else { "s" })
        };
        if let Some(r) = &self.rotation_mode {
            s.push_str(&format!(
                "; material-rotation mode {:+.3e}{} (overlap {:.2}), a mesh artefact, not counted",
                r.re,
                if r.im != 0.0 { format!("{:+.3e}i", r.im) } else { String::new() },
                r.overlap
            ));
        }
        s
    }
}

/// The number of unstable eigenvalues of [`Verdict`] (the material-rotation mode and neutral
/// modes left out; out-of-plane modes count). This is what the stability of a steady state,
/// branch stability and branch points use.
pub fn unstable_deforming_count(eigs: &[Eig]) -> usize {
    Verdict::of(eigs).unstable
}

/// The number of in-plane eigenvalues with a positive real part (not neutral; eigenvector mostly
/// in the x-y plane, `out_of_plane < 0.5`), the material-rotation mode included: `branch.csv`'s
/// `unstable_in_plane`. Not the stability verdict ([`Verdict`]).
pub fn unstable_in_plane_count(eigs: &[Eig]) -> usize {
    eigs.iter().filter(|e| e.re > 0.0 && !e.neutral && e.out_of_plane < 0.5).count()
}

/// The number of unstable in-plane eigenvalues that change the shape: those of
/// [`unstable_in_plane_count`] that are not the material-rotation mode, i.e.
/// [`Verdict::unstable_in_plane`].
pub fn unstable_shape_count(eigs: &[Eig]) -> usize {
    Verdict::of(eigs).unstable_in_plane
}

#[cfg(test)]
mod tests {
    use super::{Eig, Verdict};

    fn eig(re: f64, im: f64, oop: f64, rot: f64, neutral: bool) -> Eig {
        Eig {
            re,
            im,
            residual: 0.0,
            neutral,
            converged: true,
            out_of_plane: oop,
            material_rotation: rot,
            vector: Vec::new(),
        }
    }

    /// The verdict counts positive real parts, less neutral modes and the material-rotation mode,
    /// which it reports apart; out-of-plane modes count.
    #[test]
    fn the_verdict_leaves_the_rotation_mode_out_and_reports_it() {
        let e = [eig(5.7e-3, 0.0, 0.0, 0.999, false), eig(-0.3, 0.0, 1.0, 0.0, false)];
        let v = Verdict::of(&e);
        assert!(v.stable && v.unstable == 0, "{v:?}");
        let r = v.rotation_mode.as_ref().unwrap();
        assert_eq!((r.index, r.re), (0, 5.7e-3));
        assert!(v.describe().starts_with("stable; material-rotation mode +5.700e-3"), "{}", v.describe());
        // a buckling pair and an in-plane shape mode count; a neutral mode does not
        let e = [
            eig(0.2, 0.1, 0.9, 0.0, false),
            eig(0.2, -0.1, 0.9, 0.0, false),
            eig(0.05, 0.0, 0.0, 0.1, false),
            eig(1e-9, 0.0, 0.0, 0.0, true),
            eig(-2e-3, 0.0, 0.0, 0.98, false),
        ];
        let v = Verdict::of(&e);
        assert_eq!((v.stable, v.unstable, v.unstable_in_plane), (false, 3, 1), "{v:?}");
        assert_eq!(v.rotation_mode.as_ref().map(|r| r.index), Some(4));
        assert!(v.describe().starts_with("unstable (3 unstable eigenvalues)"), "{}", v.describe());
        // none computed: no verdict against stability, no rotation mode
        let v = Verdict::of(&[]);
        assert!(v.stable && v.rotation_mode.is_none());
    }
}
