//! Linear stability: every eigenvalue of the Jacobian right of a threshold, at a steady state.
//!
//! # Method: shift-invert Krylov–Schur with a Cayley selection
//! The operator is `S = (J_c - sigma I)^-1` (Saad, *Numerical Methods for Large Eigenvalue
//! Problems*, 2nd ed., 4.3 and 8.3). Its Krylov spaces are those of the Cayley transform
//! `C = (J_c - sigma I)^-1 (J_c - nu I) = I + (sigma - nu) S` (Meerbergen & Roose 1996, IMA J.
//! Numer. Anal. 16), whose eigenvalues `theta = (lambda - nu) / (lambda - sigma)` lie outside the
//! unit circle exactly when `Re lambda > (sigma + nu) / 2`: with `nu = 2 t - sigma` that is the
//! half-plane right of the threshold `t` ([`EigOptions::threshold`], default -0.05). So the
//! eigenvalues wanted are selected by `Re lambda > t` (the Cayley test), not by their distance from
//! the shift: the old "k nearest `sigma`" list missed a large unstable pair (issue 25).
//!
//! Each application of `S` is one GMRES solve of `(sigma I - J_c) w = -v` with the preconditioner
//! of [`super::precond`] (shift `a = sigma`) to a relative tolerance of 1e-10. The Arnoldi
//! decomposition `S V_k = V_k H_k + h v_{k+1} e_k^T` is restarted Krylov–Schur fashion (Stewart
//! 2001, SIAM J. Matrix Anal. Appl. 23; in the Ritz-vector form of Morgan 1996, Math. Comp. 65,
//! which spans the same subspace): the kept Ritz vectors (all wanted ones, then the `guard`
//! nearest the shift among the others) are orthonormalized into `Q`, `V_k Q` becomes the new
//! basis, `T = Q^T H_k Q` its projected matrix and `h e_k^T Q` the coupling row to the next
//! vector, and the Arnoldi process goes on from there. Converged Ritz vectors come first in `Q`,
//! and their coupling entries (at most `tol |mu|`) are set to zero: they are **locked**, their
//! values no longer move, and every new basis vector stays orthogonal to them. Ritz values are
//! those of the small projected matrix (faer's dense eigensolver).
//!
//! # What is certain
//! The count is **certain** when every Ritz value right of `t` has converged (Krylov residual
//! `|h y_k| / |mu| <= tol`) *and* the `guard` (default 3) Ritz values nearest the shift among
//! those left of `t` are located (`<= guard_tol`, default 1e-5: they bound the reach of the
//! statement and fill the list, and need not be resolved to `tol`): Arnoldi on `S` resolves
//! eigenvalues in the order of their distance from `sigma`, so every eigenvalue nearer `sigma`
//! than the farthest of those is among the converged ones ([`Spectrum::radius`], reported). An eigenvalue right of `t` but farther than
//! that radius from `sigma` could in principle be missed: the radius says how far the statement
//! reaches. Otherwise (restarts exhausted, more than `max_wanted` eigenvalues right of `t`, an
//! inner solve that failed) the count is a **lower bound** ([`Certainty`]). Each reported
//! eigenpair also carries its residual with the true operator, `|J_c v - lambda v| / (|v|
//! max(|lambda|, |t|))` (one or two more Jacobian products each; the floor `|t|` keeps the
//! near-zero neutral modes' residuals finite). Tested against a dense eigendecomposition of the
//! assembled `J_c` (tests/eigs_dense.rs, validation/eig-dense-check).
//!
//! # The geometric term
//! `J` contains `(dM/dx . w) F / Ca` ([`super::jacobian`]). It goes through the scene's own
//! mobility operator: summed exactly where the mobility is the direct sum (its 3x3 blocks stored
//! once per solve where they fit, [`super::jacobian::GeometricBlocks`], else
//! [`super::jacobian::geometric_direct`] per product; [`EigOptions::exact_geometric`]), and by a
//! central difference of the (frozen) FMM where the scene uses the FMM, linear in `w` to about
//! 1e-11 relative on coarse meshes and 5e-10 at 80 rings (three applications per product:
//! [`super::jacobian`]). Each inner solve's first GMRES cycle uses the fused difference instead
//! (the forces differenced with the positions, two applications, less linear: its solves stall
//! near 1e-8 at 80 rings) down to 1e-7, and the unfused product takes the solve on from there to
//! the inner tolerance, like an iterative refinement (the inner solves then use the checked GMRES). A shift whose inner solves fail
//! (near an eigenvalue, or a difference too nonlinear) is moved right (+0.07, then +0.14) and the
//! solve started again.
//!
//! # Inner solves
//! By default each application of `S` is the GMRES solve above (about 35 iterations, one
//! mobility application each). With [`EigOptions::dense`] (the setting of the continuation,
//! `crate::run::problem::SheetProblem`, and of `lamina steady`, `crate::run::steady_state`), where the mobility is the direct sum and `J_c` fits
//! ([`super::dense_jc::DenseJc::MAX_BYTES`], about 1900 nodes), `J_c` is assembled densely once
//! per state from the same terms as the products ([`super::dense_jc`]: the pair evaluations of two
//! mobility applications), `sigma I - J_c` is factorized (LU with partial pivoting, `(2/3)(3N)^3`
//! flops, one per shift tried) and each application of `S` is two triangular solves, its
//! residual checked against `J_c` (at most `1e-7` relative, as the GMRES solves). The Krylov–Schur
//! iteration, its selection and its certainty are the same; the eigenvalues agree with the
//! GMRES path's to the inner tolerance (round-off differs). The reported residuals stay those of
//! the matrix-free product, which so checks the assembly. Otherwise (the FMM, larger meshes) the
//! GMRES solves are used.
//!
//! # Double eigenvalues
//! A Krylov space from one start vector holds one direction of each eigenspace: the second copy
//! of an exactly double (semisimple) eigenvalue, which symmetric meshes can have, is found only
//! as far as round-off seeds it. With [`EigOptions::deflated_pass`] a second Krylov–Schur run
//! follows on `P S P`, `P = I - Q Q^T`, `Q` an orthonormal basis of the converged eigenvectors
//! (an invariant subspace of `S`; Saad, 4.2, Schur–Wielandt deflation), which has the other
//! eigenvalues of `S` and not those found. Its eigenvalues right of the threshold join the list
//! (the count is certain only when both runs' are); their eigenvectors are recovered by
//! Rayleigh–Ritz of `J_c` on the span of `Q` and the deflated vector, and their residuals are
//! the true operator's as for the others. Tested on a matrix with an exactly double eigenvalue
//! (tests/eigs_dense.rs).
//!
//! # Warm start
//! Along a branch, [`EigOptions::warm`] takes the previous point's invariant subspace (the
//! eigenvectors it converged, [`Spectrum::subspace`]): their sum, normalized, is the start vector,
//! so the Krylov space contains near-eigenvectors of every previously found mode from its first
//! few vectors on.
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
//! [`Verdict`] is the one definition of a stable state (used by `lamina steady`, `lamina
//! continue` and `lamina collect`): no unstable eigenvalue among those right of the threshold,
//! leaving out neutral modes and the disc's mesh-made material-rotation mode, which are reported
//! apart; `stable` only when the count is certain, `unknown` when it is a lower bound of 0.

use super::dense_jc::DenseJc;
use super::jacobian::{JvpScratch, LinPoint};
use super::krylov::{axpy, dot, gmres, gmres_linear, norm, GmresOpts};
use super::linop::{BorderedPrecond, InnerSolve, LinOp};
use super::precond::SparseLuPrecond;
use crate::model::system::{SimError, System};
use crate::Vec3;
use std::cell::RefCell;

/// One eigenvalue.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Eig {
    pub re: f64,
    pub im: f64,
    /// The residual with the true operator, `|J_c v - lambda v| / (|v| max(|lambda|, |t|))`
    /// (module docs; `t` the threshold).
    pub residual: f64,
    /// The Krylov residual estimate `|h_{k+1,k} y_k| / (|y| |mu|)` of the shift-inverted pair.
    pub ritz_residual: f64,
    /// The eigenvector is (to 1e-3) the generator of a continuous symmetry (not counted).
    pub neutral: bool,
    /// `ritz_residual <= tol` (unconverged values are estimates only).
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
    /// The eigenvector's imaginary part, same scale as `vector` (empty for a real eigenvalue).
    /// Not serialized.
    #[serde(skip)]
    pub vector_im: Vec<f64>,
}

/// Settings.
#[derive(Clone, Debug)]
pub struct EigOptions {
    /// Eigenvalues listed at least (every one right of `threshold` is computed anyway; when
    /// fewer lie there, the converged ones nearest the shift fill the list).
    pub count: usize,
    /// The half-plane `Re lambda > threshold` whose eigenvalues are all computed.
    pub threshold: f64,
    /// The shift (the pole of the Cayley transform).
    pub sigma: f64,
    /// Krylov dimension before a restart (grown to fit the kept vectors).
    pub krylov: usize,
    pub restarts: usize,
    /// Convergence of a Ritz pair: `ritz_residual <= tol`.
    pub tol: f64,
    /// How far the eigenvalues left of `threshold` that a certain count needs (the guard and the
    /// list's fill) must converge: `ritz_residual <= guard_tol`. They only have to be located,
    /// not resolved (module docs, "What is certain"); their values are then estimates (`converged`
    /// false when above `tol`), each with its residual.
    pub guard_tol: f64,
    /// At most this many eigenvalues right of `threshold` (more: the count is a lower bound).
    pub max_wanted: usize,
    /// Converged eigenvalues left of `threshold` (the nearest the shift) needed for a certain
    /// count (module docs).
    pub guard: usize,
    pub m0: f64,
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
    /// The preconditioner's coarse-mesh correction ([`super::precond::coarse`]), if any.
    pub coarse: Option<std::sync::Arc<super::precond::coarse::CoarseSpace>>,
    /// A start subspace (e.g. the previous branch point's [`Spectrum::subspace`]); vectors of
    /// another length are ignored.
    pub warm: Option<std::sync::Arc<Vec<Vec<f64>>>>,
    /// Sum the geometric term exactly ([`super::jacobian::geometric_direct`], O(N^2)) where the
    /// mobility is the direct sum (the default), instead of the central difference of the
    /// mobility operator (module docs, "The geometric term"). The difference costs two
    /// mobility applications per product in an inner solve's first GMRES pass and three after
    /// it (module docs), against one plus the O(N^2) sum, but its inner solves
    /// stalled above 1e-7 on some states (the tilted and the biaxial discs of
    /// tests/eigs_dense.rs: 1e-5 at best).
    pub exact_geometric: bool,
    /// Solve the shift-invert systems by the LU of the assembled dense `J_c`
    /// ([`super::dense_jc`]) where the mobility is the direct sum and the matrix fits
    /// ([`super::dense_jc::DenseJc::MAX_BYTES`]); elsewhere (and when `false`, the default)
    /// by preconditioned GMRES (module docs, "Inner solves").
    pub dense: bool,
    /// Run the deflated second pass (module docs, "Double eigenvalues"): finds the second copy
    /// of an exactly double eigenvalue, which one Krylov space does not contain. Costs a second
    /// Krylov–Schur run (cheap with [`EigOptions::dense`]).
    pub deflated_pass: bool,
}

impl Default for EigOptions {
    fn default() -> Self {
        EigOptions {
            count: 3,
            threshold: DEFAULT_THRESHOLD,
            sigma: 0.05,
            krylov: 40,
            restarts: 40,
            tol: 1e-8,
            guard_tol: GUARD_TOL,
            max_wanted: 60,
            guard: 3,
            m0: 1.0,
            material_rotation: None,
            in_plane: false,
            coarse: None,
            warm: None,
            exact_geometric: true,
            dense: false,
            deflated_pass: false,
        }
    }
}

/// The default [`EigOptions::guard_tol`]. With `1e-8` for these too (the tolerance of the wanted
/// ones), the 20-ring disc's certain count took 25 inner solves; with `1e-5`, 20, its fill value
/// -1.40881262 off by 3e-9 relative (`validation/eig-scale`).
pub const GUARD_TOL: f64 = 1e-5;

/// The default threshold: every eigenvalue with `Re lambda > -0.05` is computed.
pub const DEFAULT_THRESHOLD: f64 = -0.05;

/// What the eigensolver did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct EigStats {
    /// Shift-invert solves (applications of `S`).
    pub solves: usize,
    pub gmres_iterations: usize,
    pub mobility_applications: usize,
    /// Krylov–Schur restarts.
    pub restarts: usize,
    /// Every Ritz pair kept converged.
    pub converged: bool,
    /// The largest `|H Q - Q T|` of a restart relative to `|H|` (how far the kept Ritz vectors'
    /// span was from invariant; round-off when small).
    pub restart_deviation: f64,
    /// Whether a warm start was used.
    pub warm: bool,
    /// Whether the inner solves were by the LU of the dense `J_c` ([`EigOptions::dense`]).
    pub dense: bool,
    /// Dense LU factorizations (one per shift tried; 0 with GMRES).
    pub factorizations: usize,
}

/// How the count was obtained and whether it is certain (module docs, "What is certain").
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Certainty {
    /// Every eigenvalue right of the threshold converged, and `guard` left of it.
    Certain,
    /// Not all of them converged (or too many): the count is a lower bound.
    LowerBound { reason: String },
}

/// The result of [`rightmost_eigenvalues`].
#[derive(Clone, Debug)]
pub struct Spectrum {
    /// The computed eigenvalues, sorted by real part, largest first.
    pub eigs: Vec<Eig>,
    pub certainty: Certainty,
    /// The threshold and shift used.
    pub threshold: f64,
    pub sigma: f64,
    /// Every eigenvalue within this distance of `sigma` is among the converged ones (the
    /// Arnoldi order; module docs): the nearest unconverged Ritz value's distance, or that of
    /// the farthest converged one when all converged.
    pub radius: f64,
    pub stats: EigStats,
    /// An orthonormal basis of the converged eigenvectors' span (real and imaginary parts), the
    /// warm start of the next point of a branch ([`EigOptions::warm`]).
    pub subspace: std::sync::Arc<Vec<Vec<f64>>>,
}

impl Spectrum {
    /// One line on how the count was obtained.
    pub fn how(&self) -> String {
        let n = self.eigs.iter().filter(|e| e.re > self.threshold).count();
        match &self.certainty {
            Certainty::Certain => format!(
                "certain: all {n} eigenvalues right of {} converged (shift-invert Krylov-Schur at {}, complete within {:.3} of it)",
                self.threshold, self.sigma, self.radius
            ),
            Certainty::LowerBound { reason } => format!("lower bound: {reason}"),
        }
    }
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

/// `sigma I - J_c` (mean-free in, mean-free out): a [`LinOp`], applied through `&self` (the
/// system, the JVP's scratch and the application count live in a cell, [`JcState`]).
struct Shifted<'a> {
    lp: &'a LinPoint,
    sigma: f64,
    state: RefCell<JcState<'a>>,
}

/// What an application of `J_c` changes: the system's evaluation, the JVP's scratch, the
/// mean-free input `w` and its product `jw`, and the mobility applications so far.
struct JcState<'a> {
    sys: &'a mut System,
    scratch: JvpScratch,
    w: Vec<Vec3>,
    jw: Vec<Vec3>,
    apps: usize,
}

impl JcState<'_> {
    /// `y = J_c x` at `lp` (mean-free in and out; `w` keeps the mean-free `x`).
    fn apply(&mut self, lp: &LinPoint, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        self.w.as_flattened_mut().copy_from_slice(x);
        project_mean_free(self.w.as_flattened_mut());
        self.sys.jvp(lp, &self.w, &mut self.jw, &mut self.scratch)?;
        self.apps += self.scratch.mobility_applications();
        y.copy_from_slice(self.jw.as_flattened());
        project_mean_free(y);
        Ok(())
    }
}

impl Shifted<'_> {
    /// `y = J_c x` (mean-free in and out).
    fn jc(&self, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        self.state.borrow_mut().apply(self.lp, x, y)
    }

    /// The mobility applications so far.
    fn apps(&self) -> usize {
        self.state.borrow().apps
    }

    /// Use the fused central difference (`true`) or the unfused one; `false` where the
    /// geometric term is exact (no difference to choose).
    fn set_fused(&self, on: bool) -> bool {
        let mut st = self.state.borrow_mut();
        let differenced = st.scratch.central && st.scratch.exact.is_none();
        st.scratch.unfused = !(on && differenced);
        on && differenced
    }
}

impl LinOp for Shifted<'_> {
    type Error = SimError;
    fn dim(&self) -> usize {
        3 * self.lp.x.len()
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        let mut st = self.state.borrow_mut();
        st.apply(self.lp, x, y)?;
        let wf = st.w.as_flattened();
        for i in 0..y.len() {
            y[i] = self.sigma * wf[i] - y[i];
        }
        project_mean_free(y);
        Ok(())
    }
}

/// The sparse LU's solve followed by the mean-free projection (and, in-plane, the removal of the
/// z components): the inner solve of the shift-invert operator's preconditioner, a
/// [`BorderedPrecond`] with no border.
struct ProjectedLu(SparseLuPrecond, bool);
impl InnerSolve for ProjectedLu {
    fn solve_in_place(&mut self, z: &mut [f64]) {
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

/// Why the eigensolver could not run or finish. It crosses into the model's error type as
/// [`SimError::Eigen`] (boxed: the model knows no solver), and comes back out by downcasting.
#[derive(Debug, thiserror::Error)]
pub enum EigError {
    /// [`EigOptions::in_plane`] at a state that is not flat.
    #[error("in-plane eigenvalues need a flat state (every node at z = 0)")]
    InPlaneNotFlat,
    /// A threshold that is not a number left of the shift.
    #[error("eigenvalues: the threshold {threshold} must be a number left of the shift {sigma}")]
    Threshold { threshold: f64, sigma: f64 },
    /// The start vector projected to zero.
    #[error("eigenvalues: the start vector is zero")]
    ZeroStart,
    /// The first shift-invert solve failed (its reason).
    #[error("eigenvalues: the first shift-invert solve failed ({0})")]
    FirstSolve(String),
    /// A dense eigendecomposition (faer's) failed: which matrix, and faer's error.
    #[error("{what}: {why}")]
    Dense { what: &'static str, why: String },
    /// The shift-invert operator's preconditioner could not be built at the shift.
    #[error(transparent)]
    Precond(#[from] super::precond::PrecondError),
}

impl From<EigError> for SimError {
    fn from(e: EigError) -> SimError {
        SimError::Eigen(Box::new(e))
    }
}

/// A failed dense eigendecomposition of `what`.
fn dense_failed(what: &'static str, e: impl std::fmt::Debug) -> SimError {
    EigError::Dense { what, why: format!("{e:?}") }.into()
}

/// A Ritz pair of the projected matrix (one of a complex-conjugate pair: `im(mu) >= 0`).
struct Ritz {
    /// Eigenvalue of `S`.
    mu: (f64, f64),
    /// `lambda = sigma + 1/mu`.
    lam: (f64, f64),
    /// The small eigenvector, unit length (real and imaginary parts).
    yr: Vec<f64>,
    yi: Vec<f64>,
    /// `|h_{k+1,k} y_k| / |mu|`.
    resid: f64,
    wanted: bool,
}

impl Ritz {
    /// Eigenvalues this entry stands for: 2 for a complex pair.
    fn mult(&self) -> usize {
        if self.lam.1 != 0.0 {
            2
        } else {
            1
        }
    }
    fn modulus(&self) -> f64 {
        self.mu.0.hypot(self.mu.1)
    }
}

/// The Ritz pairs of the leading `k x k` block of `h` (with `h[k][k-1]` the coupling to the next
/// basis vector), in the wanted order: first those right of `t` by the modulus of the Cayley
/// transform `theta = 1 + 2 (sigma - t) mu` (largest first), then the others by `|mu|` (nearest
/// the shift first). A complex pair is one entry.
fn ritz_pairs(h: &[Vec<f64>], k: usize, sigma: f64, t: f64) -> Result<Vec<Ritz>, SimError> {
    let hm = faer::Mat::<f64>::from_fn(k, k, |i, j| h[i][j]);
    let evd = hm.eigen().map_err(|e| dense_failed("eigenvalues: projected matrix", e))?;
    let (s, u) = (evd.S(), evd.U());
    let hk1 = h[k][k - 1].abs();
    let mut out = Vec::new();
    for i in 0..k {
        let mu = (s[i].re, s[i].im);
        if mu.1 < 0.0 {
            continue;
        }
        let mut yr: Vec<f64> = (0..k).map(|r| u[(r, i)].re).collect();
        let mut yi: Vec<f64> = (0..k).map(|r| u[(r, i)].im).collect();
        if mu.1 == 0.0 {
            yi.iter_mut().for_each(|q| *q = 0.0);
        }
        let yn = (dot(&yr, &yr) + dot(&yi, &yi)).sqrt().max(1e-300);
        yr.iter_mut().for_each(|q| *q /= yn);
        yi.iter_mut().for_each(|q| *q /= yn);
        let amu = mu.0.hypot(mu.1).max(1e-300);
        let resid = hk1 * yr[k - 1].hypot(yi[k - 1]) / amu;
        let d = (mu.0 * mu.0 + mu.1 * mu.1).max(1e-300);
        let lam = (sigma + mu.0 / d, if mu.1 == 0.0 { 0.0 } else { -mu.1 / d });
        out.push(Ritz { mu, lam, yr, yi, resid, wanted: lam.0 > t });
    }
    let cayley = |r: &Ritz| (1.0 + 2.0 * (sigma - t) * r.mu.0).hypot(2.0 * (sigma - t) * r.mu.1);
    out.sort_by(|a, b| {
        b.wanted.cmp(&a.wanted).then_with(|| {
            if a.wanted {
                cayley(b).total_cmp(&cayley(a))
            } else {
                b.modulus().total_cmp(&a.modulus())
            }
        })
    });
    Ok(out)
}

/// The entries of `ritz` (in order) reported and kept: every wanted one (up to `max_wanted`
/// eigenvalues), then others until `need` eigenvalues of them. Returns the indices, and the
/// eigenvalues of each kind taken.
fn selection(ritz: &[Ritz], need: usize, max_wanted: usize) -> (Vec<usize>, usize, usize) {
    let mut idx = Vec::new();
    let (mut nw, mut no) = (0, 0);
    for (i, r) in ritz.iter().enumerate() {
        if r.wanted {
            if nw < max_wanted {
                nw += r.mult();
                idx.push(i);
            }
        } else if no < need {
            no += r.mult();
            idx.push(i);
        }
    }
    (idx, nw, no)
}

/// Settings of the Krylov–Schur core [`krylov_schur`].
#[derive(Clone, Debug)]
pub struct KsSettings {
    pub sigma: f64,
    pub threshold: f64,
    /// Basis size before a restart (grown to fit the kept vectors, up to `m_max`).
    pub krylov: usize,
    /// The largest basis (at most the dimension of the space).
    pub m_max: usize,
    pub restarts: usize,
    pub tol: f64,
    /// The convergence needed of the eigenvalues left of the threshold (the guard and fill).
    pub guard_tol: f64,
    pub max_wanted: usize,
    /// Eigenvalues left of the threshold to converge too (at least `guard`).
    pub need: usize,
    pub guard: usize,
}

impl KsSettings {
    /// The convergence a Ritz pair needs: `tol` right of the threshold, `guard_tol` left of it.
    fn tol_of(&self, r: &Ritz) -> f64 {
        if r.wanted {
            self.tol
        } else {
            self.guard_tol.max(self.tol)
        }
    }
}

/// One eigenpair of [`krylov_schur`]: `lambda`, its eigenvector `xr + i xi` (unit 2-norm) and
/// the Krylov residual estimate.
#[derive(Clone, Debug)]
pub struct KsPair {
    pub lam: (f64, f64),
    pub xr: Vec<f64>,
    pub xi: Vec<f64>,
    pub ritz_residual: f64,
    /// Found by the deflated second pass ([`krylov_schur_deflated`]): `xr + i xi` is then an
    /// eigenvector of the deflated operator, orthogonal to the first pass's eigenvectors, not of
    /// `S` itself.
    pub deflated: bool,
}

/// What [`krylov_schur`] found: the wanted pairs and the `need` others (a complex pair once,
/// with `im > 0`), how certain, and its work.
#[derive(Clone, Debug)]
pub struct KsOutcome {
    pub pairs: Vec<KsPair>,
    pub certainty: Certainty,
    /// [`Spectrum::radius`].
    pub radius: f64,
    pub solves: usize,
    pub restarts: usize,
    /// [`EigStats::restart_deviation`].
    pub deviation: f64,
}

/// The application of `S = (A - sigma I)^-1` to `v` into `w`: `Ok(Ok(()))`, or `Ok(Err(why))`
/// when the solve was not accurate.
pub type ShiftInvert<'a> = dyn FnMut(&[f64], &mut [f64]) -> Result<Result<(), String>, SimError> + 'a;

/// The shift-invert operator `w = (A - sigma I)^-1 x` of a small dense matrix `A`, as
/// [`krylov_schur`] takes it: one LU with partial pivoting (faer), then a solve per application.
/// For tests and small dense problems with a known spectrum.
pub fn dense_matrix_shift_invert(
    a: &faer::Mat<f64>,
    sigma: f64,
) -> impl FnMut(&[f64], &mut [f64]) -> Result<Result<(), String>, SimError> {
    let n = a.nrows();
    let lu = (a - faer::Mat::<f64>::identity(n, n) * faer::Scale(sigma)).partial_piv_lu();
    move |x: &[f64], w: &mut [f64]| {
        let rhs = faer::Mat::<f64>::from_fn(n, 1, |r, _| x[r]);
        let sol = faer::linalg::solvers::Solve::solve(&lu, &rhs);
        for (r, wr) in w.iter_mut().enumerate().take(n) {
            *wr = sol[(r, 0)];
        }
        Ok(Ok(()))
    }
}

/// The Krylov–Schur iteration of the module docs on `S = (A - sigma I)^-1`, given as `apply`, from
/// the start vector `v0` (in the subspace wanted; `project` maps a vector back into it and is
/// applied to every new basis vector). `dim` is the dimension of that subspace.
pub fn krylov_schur(
    v0: Vec<f64>,
    dim: usize,
    ks: &KsSettings,
    apply: &mut ShiftInvert<'_>,
    project: &dyn Fn(&mut [f64]),
) -> Result<KsOutcome, SimError> {
    let n3 = v0.len();
    let (sigma, t) = (ks.sigma, ks.threshold);
    let m_max = ks.m_max.min(dim).max(1);
    let mut m = ks.krylov.min(m_max);
    let need = ks.need.max(ks.guard);
    let nv = norm(&v0);
    if nv.is_nan() || nv <= 0.0 {
        return Err(EigError::ZeroStart.into());
    }
    let mut d = Decomposition {
        v: vec![v0.iter().map(|q| q / nv).collect()],
        h: vec![vec![0.0; m_max]; m_max + 1],
        kk: 0,
        failure: None,
        invariant: false,
        solves: 0,
    };
    let (mut restarts, mut deviation) = (0usize, 0.0f64);
    let is_done = |r: &[Ritz]| -> bool {
        let (sel, nw, no) = selection(r, need, ks.max_wanted);
        let n_wanted_all: usize = r.iter().filter(|e| e.wanted).map(|e| e.mult()).sum();
        let others: usize = r.iter().filter(|e| !e.wanted).map(|e| e.mult()).sum();
        n_wanted_all <= ks.max_wanted
            && nw == n_wanted_all
            && no >= need.min(others)
            && sel.iter().all(|&i| r[i].resid <= ks.tol_of(&r[i]))
    };
    let (ritz, k) = loop {
        let (j, early) = d.expand(m, dim, sigma, t, apply, project, &is_done)?;
        if j == 0 {
            return Err(EigError::FirstSolve(d.failure.take().unwrap_or_default()).into());
        }
        let r = match early {
            Some(r) => r,
            None => ritz_pairs(&d.h, j, sigma, t)?,
        };
        if is_done(&r) || d.failure.is_some() || d.invariant || restarts >= ks.restarts {
            break (r, j);
        }
        // Krylov–Schur restart (module docs): keep the selection, converged ones first
        restarts += 1;
        match d.restart(&r, j, &mut m, m_max, need, ks) {
            Some(dev) => deviation = deviation.max(dev),
            None => break (r, j),
        }
    };
    let certainty = certainty_of(&ritz, ks, need, d.failure.take(), d.invariant, restarts);
    let radius = ritz
        .iter()
        .filter(|r| r.resid > ks.tol_of(r))
        .map(|r| 1.0 / r.modulus().max(1e-300))
        .fold(f64::INFINITY, f64::min);
    let (sel, _, _) = selection(&ritz, need, ks.max_wanted);
    let mut pairs = Vec::new();
    for &i in &sel {
        let e = &ritz[i];
        let mut xr = vec![0.0; n3];
        let mut xi = vec![0.0; n3];
        for r in 0..k {
            axpy(e.yr[r], &d.v[r], &mut xr);
            if e.mult() == 2 {
                axpy(e.yi[r], &d.v[r], &mut xi);
            }
        }
        let nx = (dot(&xr, &xr) + dot(&xi, &xi)).sqrt().max(1e-300);
        xr.iter_mut().for_each(|q| *q /= nx);
        xi.iter_mut().for_each(|q| *q /= nx);
        pairs.push(KsPair { lam: e.lam, xr, xi, ritz_residual: e.resid, deflated: false });
    }
    Ok(KsOutcome { pairs, certainty, radius, solves: d.solves, restarts, deviation })
}

/// The Arnoldi decomposition `S V_k = V_k H_k + h v_{k+1} e_k^T` of [`krylov_schur`]: the basis
/// `v`, the projected matrix `h` (with the coupling row below it), the size `kk` of the kept
/// part after the last restart, and what the expansion met.
struct Decomposition {
    v: Vec<Vec<f64>>,
    h: Vec<Vec<f64>>,
    kk: usize,
    /// Why an inner solve failed, if one did.
    failure: Option<String>,
    /// The basis spans an invariant subspace (or the whole space).
    invariant: bool,
    /// Applications of `S` so far.
    solves: usize,
}

impl Decomposition {
    /// Expand from `kk` to `m` vectors (two-pass Gram–Schmidt), testing `is_done` on the Ritz
    /// values every 5 new vectors. Returns the size reached and, if it stopped early because
    /// `is_done`, those Ritz pairs.
    #[allow(clippy::too_many_arguments)]
    fn expand(
        &mut self,
        m: usize,
        dim: usize,
        sigma: f64,
        t: f64,
        apply: &mut ShiftInvert<'_>,
        project: &dyn Fn(&mut [f64]),
        is_done: &dyn Fn(&[Ritz]) -> bool,
    ) -> Result<(usize, Option<Vec<Ritz>>), SimError> {
        let n3 = self.v[0].len();
        let kk = self.kk;
        let (v, h) = (&mut self.v, &mut self.h);
        let mut j = kk;
        while j < m {
            let mut w = vec![0.0; n3];
            self.solves += 1;
            if let Err(why) = apply(&v[j], &mut w)? {
                self.failure = Some(why);
                break;
            }
            project(&mut w);
            let w0 = norm(&w);
            for _pass in 0..2 {
                for i in 0..=j {
                    let c = dot(&w, &v[i]);
                    h[i][j] += c;
                    axpy(-c, &v[i], &mut w);
                }
            }
            let hn = norm(&w);
            h[j + 1][j] = hn;
            j += 1;
            // an invariant subspace (w in the span of the basis to round-off, or the whole space)
            if hn <= 1e-12 * w0 || j >= dim {
                h[j][j - 1] = 0.0;
                self.invariant = true;
                v.push(vec![0.0; n3]);
                break;
            }
            v.push(w.iter().map(|x| x / hn).collect());
            if j < m && j >= kk + 5 && (j - kk).is_multiple_of(5) {
                let r = ritz_pairs(&h[..], j, sigma, t)?;
                if is_done(&r) {
                    return Ok((j, Some(r)));
                }
            }
        }
        Ok((j, None))
    }

    /// The Krylov–Schur restart of the module docs from the `j`-vector decomposition with Ritz
    /// pairs `r`: the selection (plus 4) kept, converged ones first and locked, `m` grown to
    /// leave at least 10 new vectors (up to `m_max`). Returns the deviation `|H Q - Q T| / |H|`
    /// of the kept span, or `None` where nothing could be kept.
    fn restart(
        &mut self,
        r: &[Ritz],
        j: usize,
        m: &mut usize,
        m_max: usize,
        need: usize,
        ks: &KsSettings,
    ) -> Option<f64> {
        let n3 = self.v[0].len();
        let (mut keep, _, _) = selection(r, need + 4, ks.max_wanted);
        keep.sort_by_key(|&i| if r[i].resid <= ks.tol { 0 } else { 1 });
        let cols: usize = keep.iter().map(|&i| r[i].mult()).sum();
        // room to expand: at least 10 new vectors per restart
        *m = (*m).max(cols + 10).min(m_max);
        let k = j;
        let (q, locked) = kept_basis(r, &keep, *m, ks.tol);
        let p = q.len();
        if p == 0 {
            return None;
        }
        let h = &mut self.h;
        // T = Q^T H Q, b = h_{k+1,k} e_k^T Q
        let hq: Vec<Vec<f64>> =
            (0..p).map(|c| (0..k).map(|row| (0..k).map(|s| h[row][s] * q[c][s]).sum()).collect()).collect();
        let mut tm = vec![vec![0.0; p]; p];
        let (mut dev, mut hn2) = (0.0f64, 0.0f64);
        for c in 0..p {
            for rr in 0..p {
                tm[rr][c] = dot(&q[rr], &hq[c]);
            }
            let mut e = hq[c].clone();
            for rr in 0..p {
                axpy(-tm[rr][c], &q[rr], &mut e);
            }
            dev = dev.max(norm(&e));
            hn2 = hn2.max(norm(&hq[c]));
        }
        let hk1 = h[k][k - 1];
        let mut b: Vec<f64> = (0..p).map(|c| hk1 * q[c][k - 1]).collect();
        // lock the converged ones
        for c in 0..locked {
            b[c] = 0.0;
            for row in tm.iter_mut().skip(locked) {
                row[c] = 0.0;
            }
        }
        let v = &mut self.v;
        let mut nvs: Vec<Vec<f64>> = (0..p)
            .map(|c| {
                let mut x = vec![0.0; n3];
                for s in 0..k {
                    axpy(q[c][s], &v[s], &mut x);
                }
                x
            })
            .collect();
        nvs.push(std::mem::take(&mut v[k]));
        *v = nvs;
        for row in h.iter_mut() {
            row.iter_mut().for_each(|x| *x = 0.0);
        }
        for rr in 0..p {
            h[rr][..p].copy_from_slice(&tm[rr]);
        }
        h[p][..p].copy_from_slice(&b);
        self.kk = p;
        Some(dev / hn2.max(1e-300))
    }
}

/// The orthonormalized small Ritz vectors of the entries `keep` of `r` (real and imaginary parts
/// of a pair), at most `m - 1` of them, and how many lead that are converged (`resid <= tol`,
/// all before them too): the columns of `Q` of the restart and the locked count.
fn kept_basis(r: &[Ritz], keep: &[usize], m: usize, tol: f64) -> (Vec<Vec<f64>>, usize) {
    let mut q: Vec<Vec<f64>> = Vec::new();
    let mut locked = 0usize;
    let mut all_conv_so_far = true;
    for &i in keep {
        let e = &r[i];
        let conv = e.resid <= tol;
        let parts: Vec<&Vec<f64>> = if e.mult() == 2 { vec![&e.yr, &e.yi] } else { vec![&e.yr] };
        if q.len() + parts.len() + 1 > m {
            break;
        }
        for y in parts {
            let mut c = y.clone();
            let n0 = norm(&c);
            project_out(&mut c, &q);
            let nc = norm(&c);
            if nc > 1e-8 * n0 && nc > 0.0 {
                c.iter_mut().for_each(|x| *x /= nc);
                q.push(c);
            }
        }
        all_conv_so_far &= conv;
        if all_conv_so_far {
            locked = q.len();
        }
    }
    (q, locked)
}

/// The certainty of [`krylov_schur`]'s final Ritz pairs (module docs, "What is certain").
fn certainty_of(
    ritz: &[Ritz],
    ks: &KsSettings,
    need: usize,
    failure: Option<String>,
    invariant: bool,
    restarts: usize,
) -> Certainty {
    let t = ks.threshold;
    let (sel, _, no) = selection(ritz, need, ks.max_wanted);
    let n_wanted_all: usize = ritz.iter().filter(|r| r.wanted).map(|r| r.mult()).sum();
    let others: usize = ritz.iter().filter(|r| !r.wanted).map(|r| r.mult()).sum();
    let conv = |i: usize| ritz[i].resid <= ks.tol_of(&ritz[i]);
    if let Some(f) = failure {
        Certainty::LowerBound { reason: f }
    } else if n_wanted_all > ks.max_wanted {
        Certainty::LowerBound { reason: format!("more than {} eigenvalues right of {t} (max_wanted)", ks.max_wanted) }
    } else if !sel.iter().filter(|&&i| ritz[i].wanted).all(|&i| conv(i)) {
        let u = sel.iter().filter(|&&i| ritz[i].wanted && !conv(i)).count();
        Certainty::LowerBound {
            reason: format!("{u} Ritz value(s) right of {t} unconverged after {restarts} restarts"),
        }
    } else if (no < ks.guard.min(others) && !invariant) || !sel.iter().all(|&i| conv(i)) {
        Certainty::LowerBound {
            reason: format!("the {} eigenvalues nearest the shift left of {t} did not all converge", ks.guard),
        }
    } else {
        Certainty::Certain
    }
}

/// The deflated second pass (module docs, "Double eigenvalues"): [`krylov_schur`] on
/// `P S P`, `P = I - Q Q^T` with `Q` an orthonormal basis of the converged eigenvectors of
/// `first` (an invariant subspace of `S`, so `P S P` has on the range of `P` the eigenvalues of
/// `S` less those of `first`, Schur–Wielandt deflation), from `P v0`. Its pairs are the
/// eigenvalues a single Krylov space missed (the second copy of an exactly double one); their
/// vectors are eigenvectors of `P S P` (marked [`KsPair::deflated`]; [`FirstPass::eigenvector`]
/// gives those of `S`). `start` should be another vector than the first pass's (whose
/// Krylov space missed the copy); `None` when `Q` fills the space or holds `start`.
pub fn krylov_schur_deflated(
    first: &KsOutcome,
    start: &[f64],
    dim: usize,
    ks: &KsSettings,
    apply: &mut ShiftInvert<'_>,
    project: &dyn Fn(&mut [f64]),
) -> Result<Option<KsOutcome>, SimError> {
    let conv: Vec<Vec<f64>> = first
        .pairs
        .iter()
        .filter(|p| p.ritz_residual <= ks.tol)
        .flat_map(|p| if p.lam.1 != 0.0 { vec![p.xr.clone(), p.xi.clone()] } else { vec![p.xr.clone()] })
        .collect();
    let q = orthonormal(conv);
    if q.len() + 1 >= dim {
        return Ok(None);
    }
    let deflate = |v: &mut [f64]| {
        project(v);
        project_out(v, &q);
    };
    let mut w = start.to_vec();
    deflate(&mut w);
    if norm(&w) <= 1e-8 * norm(start) {
        return Ok(None);
    }
    let dim2 = dim - q.len();
    let ks2 = KsSettings { m_max: ks.m_max.min(dim2), ..ks.clone() };
    let mut out = krylov_schur(w, dim2, &ks2, apply, &deflate)?;
    out.pairs.iter_mut().for_each(|p| p.deflated = true);
    Ok(Some(out))
}

/// [`krylov_schur`], and with `deflate` the deflated second pass
/// ([`krylov_schur_deflated`]) merged into it: its pairs right of the threshold added, the
/// count certain only when both passes' are, the work summed.
fn passes(
    v0: &[f64],
    dim: usize,
    ks: &KsSettings,
    apply: &mut ShiftInvert<'_>,
    project: &dyn Fn(&mut [f64]),
    deflate: bool,
) -> Result<KsOutcome, SimError> {
    let first = krylov_schur(v0.to_vec(), dim, ks, apply, project);
    let mut first = match first {
        Ok(f) if deflate && !f.reason_is_solve() => f,
        other => return other,
    };
    // a fresh start (not the first pass's, which may be mostly the warm subspace)
    let mut v1: Vec<f64> = (0..v0.len()).map(|i| ((i as f64 * 0.5698402909980532).fract() - 0.5) + 0.05).collect();
    project(&mut v1);
    let Some(second) = krylov_schur_deflated(&first, &v1, dim, ks, apply, project)? else { return Ok(first) };
    first.solves += second.solves;
    first.restarts += second.restarts;
    first.deviation = first.deviation.max(second.deviation);
    first.radius = first.radius.min(second.radius);
    if let (Certainty::Certain, Certainty::LowerBound { reason }) = (&first.certainty, &second.certainty) {
        first.certainty = Certainty::LowerBound { reason: format!("deflated second pass: {reason}") };
    }
    first.pairs.extend(second.pairs.into_iter().filter(|p| p.lam.0 > ks.threshold));
    Ok(first)
}

/// The eigenvalues of `J_c` at the linearization point `lp` right of [`EigOptions::threshold`]
/// (and at least [`EigOptions::count`]), sorted by real part, largest first, with how certain
/// the count is (module docs). `symmetry`: the generator of a continuous symmetry, if any, to
/// flag neutral modes. This is the one eigensolver of `lamina steady` and `lamina continue`.
pub fn rightmost_eigenvalues(
    sys: &mut System,
    lp: &LinPoint,
    symmetry: Option<&[f64]>,
    opts: &EigOptions,
) -> Result<Spectrum, SimError> {
    let n = lp.x.len();
    let n3 = 3 * n;
    check_options(lp, opts)?;
    // the geometric term through the scene's own operator (module docs)
    let exact = if opts.exact_geometric { sys.mobility().direct_kernel(n) } else { None };
    // the dense J_c and its LU where asked for and possible (module docs, "Inner solves")
    let dense = if opts.dense { DenseJc::assemble(sys, lp) } else { None };
    let mut op = Shifted {
        lp,
        sigma: opts.sigma,
        state: RefCell::new(JcState {
            sys,
            scratch: match exact {
                // the geometric blocks stored once for the many products (where they fit)
                Some(k) => {
                    let mut s = JvpScratch::exact(k);
                    s.blocks = super::jacobian::GeometricBlocks::new(&k, &lp.x, &lp.force).map(std::sync::Arc::new);
                    s
                }
                // the most linear difference; each inner solve's first GMRES cycle switches to the
                // fused one (module docs, "The geometric term")
                None => JvpScratch::central_unfused(),
            },
            w: vec![[0.0; 3]; n],
            jw: vec![[0.0; 3]; n],
            apps: 0,
        }),
    };
    let mut stats = EigStats::default();
    // the dimension of the space (mean-free; in-plane: no z)
    let dim = if opts.in_plane { 2 * n } else { 3 * n }.saturating_sub(3).max(1);
    let prep = |v: &mut [f64]| {
        project_mean_free(v);
        if opts.in_plane {
            zero_z(v);
        }
    };
    let v0 = start_vector(n3, opts, &prep, &mut stats);
    let (out, sigma) = match &dense {
        Some(d) => {
            stats.dense = true;
            op.state.get_mut().apps += DenseJc::APPLICATIONS;
            with_shift_retries(opts, dim, &mut |ks| {
                dense_shift_invert(d, opts.deflated_pass, ks, dim, &v0, &prep, &mut stats)
            })?
        }
        None => with_shift_retries(opts, dim, &mut |ks| {
            gmres_shift_invert(&mut op, opts, exact.is_some(), ks, dim, &v0, &prep, &mut stats)
        })?,
    };
    stats.restarts = out.restarts;
    stats.restart_deviation = out.deviation;
    let guard_tol = opts.guard_tol.max(opts.tol);
    stats.converged =
        out.pairs.iter().all(|p| p.ritz_residual <= if p.lam.0 > opts.threshold { opts.tol } else { guard_tol });
    let (certainty, radius) = (out.certainty.clone(), out.radius);
    let (eigs, subspace) = eigenpairs(out, &op, symmetry, opts)?;
    stats.mobility_applications = op.apps();
    Ok(Spectrum {
        eigs,
        certainty,
        threshold: opts.threshold,
        sigma,
        radius,
        stats,
        subspace: std::sync::Arc::new(orthonormal(subspace)),
    })
}

/// Refuse options [`rightmost_eigenvalues`] cannot honour at `lp`.
fn check_options(lp: &LinPoint, opts: &EigOptions) -> Result<(), SimError> {
    if opts.in_plane && lp.x.iter().any(|q| q[2] != 0.0) {
        return Err(EigError::InPlaneNotFlat.into());
    }
    if opts.threshold.is_nan() || opts.threshold >= opts.sigma || !opts.threshold.is_finite() || !opts.sigma.is_finite()
    {
        return Err(EigError::Threshold { threshold: opts.threshold, sigma: opts.sigma }.into());
    }
    Ok(())
}

/// The start vector: deterministic, plus the warm subspace ([`EigOptions::warm`]) when it fits.
fn start_vector(n3: usize, opts: &EigOptions, prep: &dyn Fn(&mut [f64]), stats: &mut EigStats) -> Vec<f64> {
    let mut v0: Vec<f64> = (0..n3).map(|i| ((i as f64 * 0.7548776662466927).fract() - 0.5) + 0.1).collect();
    prep(&mut v0);
    let nv = norm(&v0);
    v0.iter_mut().for_each(|q| *q /= nv);
    if let Some(w) = opts.warm.as_deref().filter(|w| !w.is_empty() && w.iter().all(|u| u.len() == n3)) {
        let mut s = vec![0.0; n3];
        for u in w {
            let nu = norm(u);
            if nu > 0.0 {
                axpy(1.0 / nu, u, &mut s);
            }
        }
        prep(&mut s);
        let ns = norm(&s);
        if ns > 0.0 {
            v0.iter_mut().zip(&s).for_each(|(q, si)| *q = 0.1 * *q + si / ns);
            stats.warm = true;
        }
    }
    v0
}

/// The process-wide sink of [`set_progress`].
static PROGRESS: std::sync::OnceLock<fn(&str)> = std::sync::OnceLock::new();

/// Install a process-wide sink that receives one line per shift-invert solve of the GMRES path
/// (its number, GMRES iterations, relative residual, seconds since the Krylov–Schur run began),
/// to watch a long eigenvalue solve (the library prints nothing itself; `lamina` installs one
/// under `LAMINA_EIG_PROGRESS=1`). The first call wins. Results are unchanged.
pub fn set_progress(sink: fn(&str)) {
    let _ = PROGRESS.set(sink);
}

/// Inner solves count as good to this relative residual (the floor of round-off times the stiff
/// operator's norm is about 1e-10).
const SOLVE_OK: f64 = 1e-7;

/// [`krylov_schur`] by `run` at the shift of `opts`, and where its inner solves fail (a shift
/// that meets an eigenvalue) again with the shift moved right, up to twice (+0.07, then +0.14).
/// Returns the outcome and the shift of the last run.
fn with_shift_retries(
    opts: &EigOptions,
    dim: usize,
    run: &mut dyn FnMut(&KsSettings) -> Result<KsOutcome, SimError>,
) -> Result<(KsOutcome, f64), SimError> {
    let mut sigma = opts.sigma;
    let mut attempt = 0;
    loop {
        let ks = KsSettings {
            sigma,
            threshold: opts.threshold,
            krylov: opts.krylov.max(20),
            m_max: dim.min(opts.krylov.max(20) * 5),
            restarts: opts.restarts,
            tol: opts.tol,
            guard_tol: opts.guard_tol.max(opts.tol),
            max_wanted: opts.max_wanted,
            need: opts.guard.max(opts.count),
            guard: opts.guard,
        };
        let r = run(&ks);
        let failed_early = match &r {
            Err(_) => true,
            Ok(o) => matches!(o.certainty, Certainty::LowerBound { .. }) && o.reason_is_solve(),
        };
        if failed_early && attempt < 2 {
            attempt += 1;
            sigma += 0.07 * attempt as f64;
            continue;
        }
        return r.map(|o| (o, sigma));
    }
}

/// Where an inner solve's fused GMRES pass stops (module docs, "The geometric term"): above the
/// fused product's linearity floor on fine meshes (with it alone, solves stalled at 7e-9 to 8e-9
/// at 80 rings and 1.1e-8 at 224; with the unfused product at 5e-10 at 80 rings).
const FUSED_RTOL: f64 = 1e-7;

/// One Krylov–Schur run at `ks.sigma` with the inner solves by preconditioned GMRES (module
/// docs).
#[allow(clippy::too_many_arguments)]
fn gmres_shift_invert(
    op: &mut Shifted<'_>,
    opts: &EigOptions,
    linear: bool,
    ks: &KsSettings,
    dim: usize,
    v0: &[f64],
    prep: &dyn Fn(&mut [f64]),
    stats: &mut EigStats,
) -> Result<KsOutcome, SimError> {
    let sigma = ks.sigma;
    let lp = op.lp;
    let gopts = GmresOpts { restart: 150, max_iter: 1500, rtol: 1e-10, atol: 0.0 };
    op.sigma = sigma;
    let sys: &System = op.state.get_mut().sys;
    let pc = SparseLuPrecond::new(sys, &lp.x, opts.m0, sigma)
        .map(|pc| pc.with_coarse(opts.coarse.as_ref(), sys, &lp.x, sigma, true))
        .map_err(EigError::from)?;
    let mut pc = BorderedPrecond::new(ProjectedLu(pc, opts.in_plane), 3 * lp.x.len(), vec![], vec![], vec![]);
    let op: &Shifted<'_> = op;
    let (mut its, mut solves) = (0usize, 0usize);
    let started = std::time::Instant::now();
    let mut apply = |x: &[f64], w: &mut [f64]| -> Result<Result<(), String>, SimError> {
        let its0 = its;
        w.iter_mut().for_each(|q| *q = 0.0);
        // a solve that stagnates goes on from its iterate, twice at most (a new Krylov
        // space often gets past a restart cycle's stall). With a differenced geometric term the
        // first cycle uses the fused product (2 mobility applications, less linear: module docs)
        // down to FUSED_RTOL, the others the unfused one (3) from its iterate
        let mut st = Default::default();
        let mut fused = op.set_fused(true);
        for _ in 0..3 + usize::from(fused) {
            let g = if fused { GmresOpts { rtol: FUSED_RTOL.max(gopts.rtol), ..gopts } } else { gopts };
            st = if linear { gmres_linear(op, &mut pc, x, w, &g)? } else { gmres(op, &mut pc, x, w, &g)? };
            its += st.iters;
            if st.rel_res.is_nan() || (!fused && st.rel_res <= gopts.rtol.max(1e-9)) {
                break;
            }
            fused = op.set_fused(false);
        }
        op.set_fused(false);
        let st: super::krylov::GmresStats = st;
        solves += 1;
        if let Some(sink) = PROGRESS.get() {
            sink(&format!(
                "eigs: solve {solves} at {sigma}: {} GMRES iterations, relative residual {:.1e}, {:.1} s",
                its - its0,
                st.rel_res,
                started.elapsed().as_secs_f64()
            ));
        }
        if st.rel_res.is_nan() || st.rel_res > SOLVE_OK {
            return Ok(Err(format!("a shift-invert solve at {sigma} reached only {:.1e}", st.rel_res)));
        }
        // w = S x = -(sigma - J_c)^-1 x
        w.iter_mut().for_each(|q| *q = -*q);
        Ok(Ok(()))
    };
    let r = passes(v0, dim, ks, &mut apply, prep, opts.deflated_pass);
    stats.gmres_iterations += its;
    stats.solves += solves;
    r
}

/// One Krylov–Schur run at `ks.sigma` with the inner solves by the LU of the dense
/// `sigma I - J_c` ([`DenseJc`]).
fn dense_shift_invert(
    d: &DenseJc,
    deflate: bool,
    ks: &KsSettings,
    dim: usize,
    v0: &[f64],
    prep: &dyn Fn(&mut [f64]),
    stats: &mut EigStats,
) -> Result<KsOutcome, SimError> {
    let sigma = ks.sigma;
    let mut lu = d.shifted_lu(sigma);
    stats.factorizations += 1;
    let mut solves = 0usize;
    let mut apply = |x: &[f64], w: &mut [f64]| -> Result<Result<(), String>, SimError> {
        let rel = lu.solve(d, x, w);
        solves += 1;
        if !rel.is_finite() || rel > SOLVE_OK {
            return Ok(Err(format!("a shift-invert solve at {sigma} reached only {rel:.1e} (dense LU)")));
        }
        // w = S x = -(sigma - J_c)^-1 x
        w.iter_mut().for_each(|q| *q = -*q);
        Ok(Ok(()))
    };
    let r = passes(v0, dim, ks, &mut apply, prep, deflate);
    stats.solves += solves;
    r
}

/// The reported eigenpairs of a Krylov–Schur outcome (true residuals, out-of-plane share,
/// material-rotation overlap, neutral flag; a complex pair as both members), sorted by real part,
/// and the converged eigenvectors (real and imaginary parts) for the warm-start subspace.
fn eigenpairs(
    out: KsOutcome,
    op: &Shifted<'_>,
    symmetry: Option<&[f64]>,
    opts: &EigOptions,
) -> Result<(Vec<Eig>, Vec<Vec<f64>>), SimError> {
    let n = op.lp.x.len();
    let n3 = 3 * n;
    let t = opts.threshold;
    let mut eigs = Vec::new();
    let mut subspace: Vec<Vec<f64>> = Vec::new();
    let rot = opts.material_rotation.as_ref().filter(|g| g.len() == n3);
    let sym = symmetry.filter(|s| s.len() == n3).map(|s| {
        let mut tt = s.to_vec();
        project_mean_free(&mut tt);
        tt
    });
    let mut jx = vec![0.0; n3];
    let mut jy = vec![0.0; n3];
    let recovery = if out.pairs.iter().any(|p| p.deflated) {
        Some(FirstPass::new(&out.pairs, &mut |x, y| op.jc(x, y), opts.tol)?)
    } else {
        None
    };
    for e in out.pairs {
        let (xr, xi) = match &recovery {
            Some(f) if e.deflated => f.eigenvector(&mut |x, y| op.jc(x, y), &e)?,
            _ => (e.xr, e.xi),
        };
        let complex = e.lam.1 != 0.0;
        let (lr, li) = e.lam;
        // the true residual |J_c x - lambda x| (complex x = xr + i xi, unit norm)
        op.jc(&xr, &mut jx)?;
        let mut rr2 = 0.0;
        if complex {
            op.jc(&xi, &mut jy)?;
            for q in 0..n3 {
                let a = jx[q] - (lr * xr[q] - li * xi[q]);
                let b = jy[q] - (lr * xi[q] + li * xr[q]);
                rr2 += a * a + b * b;
            }
        } else {
            for q in 0..n3 {
                let a = jx[q] - lr * xr[q];
                rr2 += a * a;
            }
        }
        let residual = rr2.sqrt() / lr.hypot(li).max(t.abs()).max(1e-300);
        let all = (dot(&xr, &xr) + dot(&xi, &xi)).max(1e-300);
        let zz: f64 = (0..n).map(|q| xr[3 * q + 2].powi(2) + xi[3 * q + 2].powi(2)).sum();
        let out_of_plane = zz / all;
        let material_rotation = match rot {
            Some(g) => {
                let gn = norm(g);
                let (cr, ci) = (dot(&xr, g), dot(&xi, g));
                if gn > 0.0 {
                    (cr * cr + ci * ci).sqrt() / (gn * all.sqrt())
                } else {
                    0.0
                }
            }
            None => 0.0,
        };
        let neutral = match &sym {
            Some(tt) if !complex => {
                let nt = norm(tt);
                nt > 0.0 && (dot(tt, &xr) / (nt * norm(&xr).max(1e-300))).abs() > 1.0 - 1e-3 && lr.abs() < 1e-4
            }
            _ => false,
        };
        let converged = e.ritz_residual <= opts.tol;
        // the warm start of the next branch point takes the located ones too (a start vector)
        if e.ritz_residual <= opts.guard_tol.max(opts.tol) {
            subspace.push(xr.clone());
            if complex {
                subspace.push(xi.clone());
            }
        }
        // the real part alone, unit length (the branch direction of a real mode)
        let nr = norm(&xr).max(1e-300);
        let base = Eig {
            re: lr,
            im: li,
            residual,
            ritz_residual: e.ritz_residual,
            neutral,
            converged,
            out_of_plane,
            material_rotation,
            vector: xr.iter().map(|q| q / nr).collect(),
            vector_im: if complex { xi.iter().map(|q| q / nr).collect() } else { Vec::new() },
        };
        if complex {
            let mut c = base.clone();
            c.im = -li;
            c.vector_im.iter_mut().for_each(|q| *q = -*q);
            eigs.push(base);
            eigs.push(c);
        } else {
            eigs.push(base);
        }
    }
    eigs.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    Ok((eigs, subspace))
}

/// A product `y = A x` (the operator whose eigenvectors [`FirstPass`] recovers).
pub type Product<'a> = dyn FnMut(&[f64], &mut [f64]) -> Result<(), SimError> + 'a;

/// The first pass's converged eigenvectors, orthonormalized (`q`), and `A q`: the basis in
/// which the eigenvectors of the deflated pass are recovered ([`FirstPass::eigenvector`]).
pub struct FirstPass {
    q: Vec<Vec<f64>>,
    jq: Vec<Vec<f64>>,
}

impl FirstPass {
    /// From the pairs of a first pass (those not [`KsPair::deflated`] with `ritz_residual <=
    /// tol`) and the operator `a` (`J_c`).
    pub fn new(pairs: &[KsPair], a: &mut Product<'_>, tol: f64) -> Result<FirstPass, SimError> {
        let conv: Vec<Vec<f64>> = pairs
            .iter()
            .filter(|p| !p.deflated && p.ritz_residual <= tol)
            .flat_map(|p| if p.lam.1 != 0.0 { vec![p.xr.clone(), p.xi.clone()] } else { vec![p.xr.clone()] })
            .collect();
        let q = orthonormal(conv);
        let mut jq = Vec::with_capacity(q.len());
        for v in &q {
            let mut y = vec![0.0; v.len()];
            a(v, &mut y)?;
            jq.push(y);
        }
        Ok(FirstPass { q, jq })
    }

    /// The eigenvector of `J_c` for the deflated pass's pair `p`: Rayleigh–Ritz of `J_c` on the
    /// span of `q` and `p`'s vector (an eigenvector of `P S P` is `P` of one of `S`, so that
    /// span holds it), the Ritz pair nearest `p`'s eigenvalue with the largest weight on the new
    /// directions (a double eigenvalue's first copy has none). Unit 2-norm, real and imaginary
    /// parts.
    pub fn eigenvector(&self, a: &mut Product<'_>, p: &KsPair) -> Result<(Vec<f64>, Vec<f64>), SimError> {
        let complex = p.lam.1 != 0.0;
        let mut w = self.q.clone();
        let mut jw = self.jq.clone();
        let k0 = w.len();
        for part in if complex { vec![&p.xr, &p.xi] } else { vec![&p.xr] } {
            let mut u = part.clone();
            project_out(&mut u, &w);
            let nu = norm(&u);
            if nu > 1e-10 {
                u.iter_mut().for_each(|x| *x /= nu);
                let mut y = vec![0.0; u.len()];
                a(&u, &mut y)?;
                w.push(u);
                jw.push(y);
            }
        }
        let k = w.len();
        if k == k0 {
            return Ok((p.xr.clone(), p.xi.clone()));
        }
        let h = faer::Mat::<f64>::from_fn(k, k, |r, c| dot(&w[r], &jw[c]));
        let evd = h.eigen().map_err(|e| dense_failed("eigenvalues: deflated pair", e))?;
        let (s, u) = (evd.S(), evd.U());
        let (lr, li) = p.lam;
        let score = |i: usize| {
            let new: f64 = (k0..k).map(|r| u[(r, i)].re.powi(2) + u[(r, i)].im.powi(2)).sum();
            ((s[i].re - lr).hypot(s[i].im - li), -new)
        };
        let best = (0..k)
            .min_by(|&a, &b| {
                let (da, na) = score(a);
                let (db, nb) = score(b);
                // nearest first; within round-off of the nearest, the most weight on the new part
                if (da - db).abs() <= 1e-8 * (1.0 + lr.hypot(li)) {
                    na.total_cmp(&nb).then(a.cmp(&b))
                } else {
                    da.total_cmp(&db)
                }
            })
            .unwrap_or(0);
        let n3 = w[0].len();
        let (mut xr, mut xi) = (vec![0.0; n3], vec![0.0; n3]);
        for r in 0..k {
            axpy(u[(r, best)].re, &w[r], &mut xr);
            axpy(u[(r, best)].im, &w[r], &mut xi);
        }
        if !complex {
            xi.iter_mut().for_each(|x| *x = 0.0);
        }
        let nx = (dot(&xr, &xr) + dot(&xi, &xi)).sqrt().max(1e-300);
        xr.iter_mut().for_each(|x| *x /= nx);
        xi.iter_mut().for_each(|x| *x /= nx);
        Ok((xr, xi))
    }
}

/// `u` less its components along the orthonormal `basis`: classical Gram–Schmidt, twice
/// ("twice is enough": Giraud, Langou & Rozložník 2005), in the basis's order.
fn project_out(u: &mut [f64], basis: &[Vec<f64>]) {
    for _pass in 0..2 {
        for b in basis {
            let d = dot(u, b);
            axpy(-d, b, u);
        }
    }
}

/// An orthonormal basis of the span of `vs` (two Gram–Schmidt passes; nearly dependent vectors
/// dropped).
fn orthonormal(vs: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let mut basis: Vec<Vec<f64>> = Vec::new();
    for mut u in vs {
        project_out(&mut u, &basis);
        let nu = norm(&u);
        if nu > 1e-8 {
            u.iter_mut().for_each(|q| *q /= nu);
            basis.push(u);
        }
    }
    basis
}

impl KsOutcome {
    /// Whether it stopped on a failed inner solve.
    fn reason_is_solve(&self) -> bool {
        matches!(&self.certainty, Certainty::LowerBound { reason } if reason.contains("shift-invert solve"))
    }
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

/// The three outcomes of a stability verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Label {
    /// No unstable eigenvalue, and the count is certain.
    Stable,
    /// At least one unstable eigenvalue (certain or not, those found are there).
    Unstable,
    /// None found, but the count is only a lower bound (or none was computed).
    Unknown,
}

impl Label {
    /// `stable`, `unstable` or `unknown`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Label::Stable => "stable",
            Label::Unstable => "unstable",
            Label::Unknown => "unknown",
        }
    }
}

/// The stability verdict of a steady state: the one definition that `lamina steady`,
/// `lamina continue` (every point's `unstable`) and `lamina collect` (its `stability` column)
/// print and write.
///
/// **Unstable** eigenvalues are those of the computed ones (every one right of the threshold,
/// [`rightmost_eigenvalues`]) with a positive real part, except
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
/// Both kinds are identified by their eigenvector and reported apart (`neutral`,
/// `rotation_mode`). A mode that is both (a flat disc in biaxial flow: the material rotation is
/// then the flow's symmetry) is reported once, as neutral. Out-of-plane modes count (buckling). Rigid translations are not in the
/// spectrum at all (the shape subspace, module docs). The verdict is **stable** when none is
/// unstable and the count is certain ([`Certainty`]), **unstable** when one is, **unknown**
/// otherwise.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Verdict {
    /// `stable`, `unstable` or `unknown`.
    #[serde(default = "unknown_label")]
    pub verdict: Label,
    /// `verdict == stable`.
    pub stable: bool,
    /// The number of unstable eigenvalues (complex pairs count twice).
    pub unstable: usize,
    /// Of those, the ones whose eigenvector lies mostly in the x-y plane (`out_of_plane < 0.5`).
    pub unstable_in_plane: usize,
    /// Whether the count is certain to the solver's tolerance ([`Certainty::Certain`]).
    #[serde(default)]
    pub certain: bool,
    /// How the count was obtained ([`Spectrum::how`]; empty for a verdict of bare eigenvalues).
    #[serde(default)]
    pub how: String,
    /// The threshold: every eigenvalue right of it was computed.
    #[serde(default)]
    pub threshold: f64,
    /// The neutral modes of a continuous symmetry among them (`[re, im]`), not counted.
    #[serde(default)]
    pub neutral: Vec<[f64; 2]>,
    /// The material-rotation mode, when one is among the computed eigenvalues (the one of
    /// largest overlap).
    pub rotation_mode: Option<RotationMode>,
}

fn unknown_label() -> Label {
    Label::Unknown
}

impl Verdict {
    /// The verdict of bare eigenvalues `eigs`, not known to be complete: `unstable` when one
    /// is, else `unknown` (see [`Verdict::of_spectrum`] for the certain one).
    pub fn of(eigs: &[Eig]) -> Verdict {
        Self::counted(eigs, false, String::new(), DEFAULT_THRESHOLD)
    }

    /// The verdict of a computed spectrum (see the type's docs).
    pub fn of_spectrum(s: &Spectrum) -> Verdict {
        Self::counted(&s.eigs, s.certainty == Certainty::Certain, s.how(), s.threshold)
    }

    fn counted(eigs: &[Eig], certain: bool, how: String, threshold: f64) -> Verdict {
        let unstable = eigs.iter().filter(|e| e.is_unstable()).count();
        let unstable_in_plane = eigs.iter().filter(|e| e.is_unstable() && e.out_of_plane < 0.5).count();
        let rotation_mode = eigs
            .iter()
            .enumerate()
            // a neutral mode is a true symmetry (the rotation about z of an axisymmetric flow,
            // whose eigenvector is the material rotation's too): reported once, as neutral
            .filter(|(_, e)| e.is_rotation_mode() && !e.neutral)
            .max_by(|a, b| a.1.material_rotation.total_cmp(&b.1.material_rotation).then(b.0.cmp(&a.0)))
            .map(|(index, e)| RotationMode { index, re: e.re, im: e.im, overlap: e.material_rotation });
        let neutral = eigs.iter().filter(|e| e.neutral).map(|e| [e.re, e.im]).collect();
        let verdict = if unstable > 0 {
            Label::Unstable
        } else if certain {
            Label::Stable
        } else {
            Label::Unknown
        };
        Verdict {
            verdict,
            stable: verdict == Label::Stable,
            unstable,
            unstable_in_plane,
            certain,
            how,
            threshold,
            neutral,
            rotation_mode,
        }
    }

    /// One line for people: `stable`, `unstable (N unstable eigenvalues)` or `unknown (...)`,
    /// whether the count is certain, then the modes reported apart.
    pub fn describe(&self) -> String {
        let mut s = match self.verdict {
            Label::Stable => "stable".to_string(),
            Label::Unstable => format!(
                "unstable ({}{} unstable eigenvalue{})",
                if self.certain { "" } else { "at least " },
                self.unstable,
                if self.unstable == 1 { "" } else { "s" }
            ),
            Label::Unknown => "unknown (no unstable eigenvalue found, but the count is not certain)".to_string(),
        };
        if !self.how.is_empty() {
            s.push_str(&format!(" [{}]", self.how));
        }
        if let Some(r) = &self.rotation_mode {
            s.push_str(&format!(
                "; material-rotation mode {:+.3e}{} (overlap {:.2}), a mesh artefact, not counted",
                r.re,
                if r.im != 0.0 { format!("{:+.3e}i", r.im) } else { String::new() },
                r.overlap
            ));
        }
        if !self.neutral.is_empty() {
            s.push_str(&format!("; {} neutral symmetry mode(s), not counted", self.neutral.len()));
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

/// The full Jacobian `J_c` on the shape subspace, assembled column by column from Jacobian
/// products (the geometric term exact where the mobility is the direct sum, a central
/// difference of the FMM otherwise), and all its eigenvalues by faer's dense eigensolver
/// (sorted by real part, largest first). The translations, which `J_c` maps to zero, are sent
/// to `-1e3` first (`J_c - 1e3 (I - P_c)`), out of any threshold's way. For checks of
/// [`rightmost_eigenvalues`]: `3N` products and an `O((3N)^3)` decomposition.
pub fn dense_eigenvalues(sys: &mut System, lp: &LinPoint) -> Result<Vec<(f64, f64)>, SimError> {
    let n = lp.x.len();
    let n3 = 3 * n;
    let mut s = match sys.mobility().direct_kernel(n) {
        Some(k) => {
            let mut s = JvpScratch::exact(k);
            s.blocks = super::jacobian::GeometricBlocks::new(&k, &lp.x, &lp.force).map(std::sync::Arc::new);
            s
        }
        None => JvpScratch::central_unfused(),
    };
    let mut m = faer::Mat::<f64>::zeros(n3, n3);
    let mut w = vec![[0.0; 3]; n];
    let mut jw = vec![[0.0; 3]; n];
    for j in 0..n3 {
        let mut e = vec![0.0; n3];
        e[j] = 1.0;
        project_mean_free(&mut e);
        w.as_flattened_mut().copy_from_slice(&e);
        sys.jvp(lp, &w, &mut jw, &mut s)?;
        let c = jw.as_flattened_mut();
        project_mean_free(c);
        for i in 0..n3 {
            let ident = if i == j { 1.0 } else { 0.0 };
            m[(i, j)] = c[i] - 1e3 * (ident - e[i]);
        }
    }
    let ev = m.eigenvalues().map_err(|e| dense_failed("dense eigenvalues", e))?;
    let mut ev: Vec<(f64, f64)> = ev.iter().map(|z| (z.re, z.im)).collect();
    ev.sort_by(|a, b| b.0.total_cmp(&a.0).then(b.1.total_cmp(&a.1)));
    Ok(ev)
}

#[cfg(test)]
mod tests {
    use super::{Eig, Label, Verdict};

    fn eig(re: f64, im: f64, oop: f64, rot: f64, neutral: bool) -> Eig {
        Eig {
            re,
            im,
            residual: 0.0,
            ritz_residual: 0.0,
            neutral,
            converged: true,
            out_of_plane: oop,
            material_rotation: rot,
            vector: Vec::new(),
            vector_im: Vec::new(),
        }
    }

    /// The verdict counts positive real parts, less neutral modes and the material-rotation mode,
    /// which it reports apart; out-of-plane modes count.
    #[test]
    fn the_verdict_leaves_the_rotation_mode_out_and_reports_it() {
        let e = [eig(5.7e-3, 0.0, 0.0, 0.999, false), eig(-0.3, 0.0, 1.0, 0.0, false)];
        // bare eigenvalues are not known to be complete: unknown, not stable
        let v = Verdict::of(&e);
        assert!(!v.stable && v.unstable == 0 && v.verdict == Label::Unknown, "{v:?}");
        let v = Verdict::counted(&e, true, "certain: test".into(), -0.05);
        assert!(v.stable && v.unstable == 0 && v.verdict == Label::Stable, "{v:?}");
        let r = v.rotation_mode.as_ref().unwrap();
        assert_eq!((r.index, r.re), (0, 5.7e-3));
        assert!(
            v.describe().starts_with("stable [certain: test]; material-rotation mode +5.700e-3"),
            "{}",
            v.describe()
        );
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
        assert!(v.describe().starts_with("unstable (at least 3 unstable eigenvalues)"), "{}", v.describe());
        assert_eq!(v.neutral, vec![[1e-9, 0.0]]);
        // biaxial flow: the rotation about z is a symmetry, and its eigenvector is the material
        // rotation's: one neutral mode, not also a mesh-made rotation mode
        let v = Verdict::counted(&[eig(1e-14, 0.0, 0.0, 1.0, true)], true, "certain: test".into(), -0.05);
        assert!(v.stable && v.rotation_mode.is_none() && v.neutral.len() == 1, "{v:?}");
        assert!(!v.describe().contains("material-rotation"), "{}", v.describe());
        // none computed: unknown, no rotation mode
        let v = Verdict::of(&[]);
        assert!(!v.stable && v.verdict == Label::Unknown && v.rotation_mode.is_none());
    }

    /// Options the solver cannot honour are refused with a typed [`super::EigError`] (not an
    /// "invalid mesh" message), which crosses into the model's error type and comes back out
    /// by downcasting.
    #[test]
    fn refused_options_are_typed_eigensolver_errors() {
        use super::{check_options, EigError, EigOptions};
        use crate::model::system::SimError;
        let x = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 1e-3]];
        let lp = crate::solve::jacobian::LinPoint {
            x,
            force: vec![[0.0; 3]; 3],
            u: vec![[0.0; 3]; 3],
            g: vec![[0.0; 3]; 3],
            diag: Default::default(),
        };
        let eigen = |e: SimError| match e {
            SimError::Eigen(b) => *b.downcast::<EigError>().expect("an EigError"),
            other => panic!("{other:?}"),
        };
        let e = eigen(check_options(&lp, &EigOptions { in_plane: true, ..Default::default() }).unwrap_err());
        assert!(matches!(e, EigError::InPlaneNotFlat), "{e:?}");
        assert_eq!(e.to_string(), "in-plane eigenvalues need a flat state (every node at z = 0)");
        let o = EigOptions { threshold: 1.0, sigma: 0.5, ..Default::default() };
        let e = eigen(check_options(&lp, &o).unwrap_err());
        assert!(matches!(e, EigError::Threshold { threshold: 1.0, sigma: 0.5 }), "{e:?}");
        assert_eq!(e.to_string(), "eigenvalues: the threshold 1 must be a number left of the shift 0.5");
        assert!(check_options(&lp, &EigOptions::default()).is_ok());
    }
}
