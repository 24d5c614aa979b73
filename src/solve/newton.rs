//! Steady states by Newton–Krylov with pseudo-transient continuation and bordered phase
//! conditions.
//!
//! # The problem
//! A steady state solves `G(x) = v_inf(x) + M(x) F(x) / Ca = 0`. The flows' continuous symmetries
//! leave `J = dG/dx` singular on their generators, so each gets a bordered unknown and a phase
//! condition (Doedel et al., AUTO; Kuznetsov, *Elements of Applied Bifurcation Theory*, 10.2):
//!
//! `R(x, lam) = G(x) + lam t = 0`,  `phi(x) = t · (x - x_ref) = 0`,
//!
//! with `t` the unit generator: planar extension `[x, 0, -z]`, a rigid translation along `y`
//! (`G(x + c e_y) = G(x)`); biaxial `[x/2, y/2, -z]` and uniaxial, the rotation about `z` through
//! the reference centroid. At a solution `lam` is the drift speed along the symmetry orbit (zero
//! for a true steady state; it is reported). Translations along stretched or compressed axes are
//! not neutral (`G(x + c) = G(x) + L c`): the stagnation point pins them.
//!
//! # Globalization: pseudo-transient continuation (Kelley & Keyes 1998, "switched evolution
//! relaxation")
//! Each step solves `[[I/dt - J, -t], [t^T, 0]] [dx; dlam] = [R; -phi]`, i.e. one linearly
//! implicit Euler step of `dx/dt = G` of size `dt`, which from a rest state follows the physical
//! relaxation (stiff modes are damped for any `dt`). `dt` grows by the squared residual ratio
//! (`dt_{k+1} = dt_k (|R_{k-1}| / |R_k|)^2`, at most x10 per step; [`SER_EXPONENT`]) until `I/dt`
//! is negligible and the iteration is Newton's. A step that makes an element invalid or raises the residual more than
//! [`REJECT_GROWTH`]-fold is retried with a quarter of `dt`.
//!
//! Pseudo-time follows physical time, so near an *unstable* steady state (even a weakly unstable
//! one: the disc's material-rotation mode, `+0.004`) it drifts away along the growing mode: the
//! residual then rises slowly, SER shrinks `dt`, and the iteration never converges (measured: a
//! stretched Yeoh disc started from its time-stepped state, residual 7e-8 rising to 8e-7 over 200
//! steps). So the iteration switches to pure Newton (`dt = dt_newton`) once the residual is below
//! `newton_switch` (1e-6), or has risen on [`RISING_STEPS`] consecutive steps below 1e-3, or has
//! not halved in [`STAGNANT_STEPS`] steps below 1e-2 (SER cycling, `dt` never growing): Newton
//! converges to a steady state whatever its stability, `J` being regular there. The linear systems are solved with
//! right-preconditioned GMRES ([`super::krylov`], preconditioner [`super::precond`]) to a relative
//! tolerance `eta = clamp(0.01 sqrt(rel), 1e-4, 1e-2)` (inexact Newton, Eisenstat–Walker type; the
//! floor 1e-4 keeps GMRES above the ~1e-6 linearity floor of the one-sided difference),
//! so convergence is superlinear until the floor, then linear with a factor of about 1e-4 per step.
//!
//! # Convergence
//! `rel = |R|_2 / |v_inf(x)|_2 <= tol` (default 1e-10). A state whose extent along the extension
//! axis exceeds `max_stretch` times its rest extent stops the solve with "no steady state".

use super::eigs::project_mean_free;
use super::jacobian::{JvpScratch, LinPoint};
use super::krylov::{gmres, gmres_linear, norm, GmresOpts, GmresStats};
use super::linop::{Bordered, BorderedPrecond, InnerSolve, LinOp, Subspace};
use super::precond::coarse::CoarseSpace;
use super::precond::{LocalPart, ReuseStats, SparseLuPrecond};
use crate::model::flow::{Flow, FlowKind};
use crate::model::system::{SimError, System};
use crate::Vec3;
use std::cell::{Cell, RefCell};
use std::sync::Arc;
use std::time::Instant;

/// The first pseudo-time step from the flat rest state. Measured (`lamina steady`, Newton steps
/// and mobility applications, 2026-12-16; dt0 = 0.1 / 0.3 / 1): disc, 20 rings, Ca 0.1: 6/5/6
/// steps (129/117/175 applications); Ca 0.3: 9/7/6 (171/151/133); Ca 0.335: 11/8/8
/// (245/181/217); Ca 0.339 (next to the fold 0.33996): 12/9/9 (285/229/253); square (32) Ca 0.2,
/// rectangle (16) Ca 0.225, biaxial disc Ca 0.385, Yeoh disc c = 2e-5 Ca 0.33 at 0.1 / 0.3: 169/169,
/// 277/269, 163/141, 215/187. From any other start it is [`DT0`]: a tilted disc (Ca 0.3,
/// `init.rotate = [30, 15, 0]`) took 18 steps (530 applications) at 0.1 and 56 (2387) at 0.3, the
/// pseudo-time then skipping over the rotation back into the plane.
pub const DT0_FROM_REST: f64 = 0.3;

/// The first pseudo-time step from any start other than the rest state ([`DT0_FROM_REST`]).
pub const DT0: f64 = 0.1;

/// The default relative residual of a steady state (`lamina steady --tol`) where the mobility is
/// exact (the direct sum).
pub const TOL: f64 = 1e-10;

/// With an approximate mobility (the FMM at relative accuracy `tau`, [`crate::model::mobility::Mobility::tolerance`])
/// the residual `v_inf + M F / Ca` is known only to about `tau |M F / Ca| ~ tau |v_inf|`, so the
/// default tolerance is `max(TOL, FMM_RESIDUAL_FLOOR * tau)` ([`residual_floor`]). Measured
/// (validation/mesh-convergence, FMM at `tau = 1e-6`, disc at Ca 0.3): Newton's residual stalls at
/// 9e-9 (56 rings) and 2.7e-8 (80 rings) and never reaches the direct sum's 1e-10; the FMM's
/// measured errors are 5-20x below `tau` (validation/fmm). `0.1 tau` sits above those stalls and
/// at about the level of the FMM's own error.
pub const FMM_RESIDUAL_FLOOR: f64 = 0.1;

/// The smallest relative residual worth asking for with a mobility of relative accuracy
/// `tau` (`None`: exact): `FMM_RESIDUAL_FLOOR * tau`, or 0.
pub fn residual_floor(tau: Option<f64>) -> f64 {
    tau.map_or(0.0, |t| FMM_RESIDUAL_FLOOR * t)
}

/// A step raising the residual by more than this factor is rejected.
pub const REJECT_GROWTH: f64 = 10.0;

/// A flow without steady states of the kind the steady solver looks for ([`Phase::for_flow`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PhaseError {
    /// Simple shear: a free sheet rotates.
    #[error(
        "simple shear has no steady states for a free sheet (it rotates: vorticity); steady/continue need an extensional flow"
    )]
    Shear,
}

/// The continuous symmetry removed by a phase condition.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// No neutral direction.
    None,
    /// Rigid translation along y (planar extension).
    TranslateY,
    /// Rigid rotation about z (biaxial, uniaxial extension).
    RotateZ,
}

impl Phase {
    /// The phase condition a flow needs; `Err` for flows without steady states of this kind.
    pub fn for_flow(flow: &Flow) -> Result<Phase, PhaseError> {
        match flow.kind {
            FlowKind::Planar => Ok(Phase::TranslateY),
            FlowKind::Biaxial | FlowKind::Uniaxial => Ok(Phase::RotateZ),
            FlowKind::Shear => Err(PhaseError::Shear),
        }
    }

    /// The bordered phase condition's vector: the rotation generator (translations need none:
    /// the solver works on mean-free displacements, see the module docs).
    pub fn border(&self, x: &[Vec3]) -> Option<Vec<f64>> {
        match self {
            Phase::RotateZ => self.generator(x),
            _ => None,
        }
    }

    /// The unit generator at `x` (flat, `3 N`), or `None`.
    pub fn generator(&self, x: &[Vec3]) -> Option<Vec<f64>> {
        let n = x.len();
        let mut t = vec![0.0; 3 * n];
        match self {
            Phase::None => return None,
            Phase::TranslateY => {
                for i in 0..n {
                    t[3 * i + 1] = 1.0;
                }
            }
            Phase::RotateZ => {
                let c = centroid(x);
                for i in 0..n {
                    t[3 * i] = -(x[i][1] - c[1]);
                    t[3 * i + 1] = x[i][0] - c[0];
                }
            }
        }
        let s = norm(&t);
        if s == 0.0 {
            return None;
        }
        t.iter_mut().for_each(|v| *v /= s);
        Some(t)
    }
}

use crate::model::observables::{centroid, extent, shift};

/// The exponent `p` of the switched evolution relaxation, `dt_{k+1} = dt_k (|R_{k-1}| / |R_k|)^p`
/// (Mulder & van Leer 1985 use `p` in 1..2). Measured on the paper mesh from rest (841 nodes,
/// planar extension, Ca = 0.2, 0.25, 0.3, 0.33): `p = 2` takes 7, 8, 9, 10 steps and 1088 mobility
/// applications in all against 9, 11, 13, 16 and 1262 with `p = 1` (`p = 1.5`: 1212), to the same
/// states; above the critical Ca (0.36, 0.4) both still stretch past `max_stretch` ("no steady
/// state", though at Ca = 0.36 after 757 applications instead of 353), and between the folds of
/// the `c = 2e-5` S-curve (Ca = 0.32, 0.33) both reach the lower branch. A residual ratio near 1
/// (slow physical relaxation) gives nearly the same `dt` either way (validation/newton/README.md).
pub const SER_EXPONENT: i32 = 2;

/// Consecutive steps with a rising residual (below 1e-3) after which pseudo-transient
/// continuation hands over to pure Newton.
pub const RISING_STEPS: usize = 3;

/// Steps without halving the residual (below [`STAGNANT_BELOW`]) after which pseudo-transient
/// continuation hands over to pure Newton. Measured: a tilted 100-ring disc (Ca 0.3, FMM,
/// `init.rotate = [30, 15, 0]`) came back to the plane by step 9 and then cycled for 6+ steps
/// between residuals 3.6e-4 and 1.2e-3 with `dt` between 20 and 97 (SER raising `dt` after every
/// fall, the next step rising again: never [`RISING_STEPS`] rises in a row), 40 s a step on one
/// thread, while the slow in-plane rotation mode (eigenvalue about -0.001,
/// validation/mesh-convergence) needs `dt` of order 1e3 to be damped.
pub const STAGNANT_STEPS: usize = 5;

/// Residual below which [`STAGNANT_STEPS`] applies (far from a steady state a slow physical
/// relaxation is what pseudo-time is for).
pub const STAGNANT_BELOW: f64 = 1e-2;

/// Settings of the steady solver.
#[derive(Clone, Debug)]
pub struct SteadyOptions {
    /// Relative residual `|R| / |v_inf(x)|` to reach.
    pub tol: f64,
    /// Newton / pseudo-transient steps allowed.
    pub max_iter: usize,
    /// First pseudo-time step ([`DT0`]; [`DT0_FROM_REST`] from the flat rest state).
    pub dt0: f64,
    /// Largest pseudo-time step before the iteration counts as pure Newton (`I/dt` dropped).
    pub dt_newton: f64,
    /// Relative residual below which the iteration is pure Newton.
    pub newton_switch: f64,
    /// GMRES restart length and iteration cap per linear solve.
    pub restart: usize,
    pub max_krylov: usize,
    /// Stop when the extent along `axis` exceeds `max_stretch * l_rest`.
    pub max_stretch: f64,
    pub l_rest: f64,
    pub axis: usize,
    /// Self-mobility of the preconditioner.
    pub m0: f64,
    /// The coarse-mesh correction of the preconditioner ([`super::precond::coarse`]), if any.
    pub coarse: Option<Arc<CoarseSpace>>,
    /// The preconditioner's local part; `None`: [`LocalPart::default_for`] the system.
    pub local: Option<LocalPart>,
    /// Keep the preconditioner's factorization across steps where it still serves
    /// ([`REUSE_SHIFT`], [`REFACTOR_ITERATIONS`]); `false`: refactorize at every step.
    pub reuse_factorization: bool,
    /// A flag set (to the signal's number) by SIGINT / SIGTERM: checked before each step, a set
    /// flag ends the solve with `converged: false` and the reason "interrupted by signal N",
    /// keeping the last accepted iterate.
    pub interrupt: Option<Arc<std::sync::atomic::AtomicUsize>>,
}

impl Default for SteadyOptions {
    fn default() -> Self {
        SteadyOptions {
            tol: TOL,
            max_iter: 200,
            dt0: DT0,
            dt_newton: 1e8,
            newton_switch: 1e-6,
            restart: 80,
            max_krylov: 800,
            max_stretch: 20.0,
            l_rest: 2.0,
            axis: 0,
            m0: 1.0,
            coarse: None,
            local: None,
            reuse_factorization: true,
            interrupt: None,
        }
    }
}

/// One row of `newton.csv`.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct NewtonRecord {
    pub iter: usize,
    /// Relative residual after the step.
    pub residual: f64,
    pub gmres_iters: usize,
    pub gmres_rel: f64,
    /// Pseudo-time step of this step (`inf` for pure Newton).
    pub dt: f64,
    /// Step norm `|dx|_inf`.
    pub step: f64,
    pub lambda: f64,
    pub l: f64,
    pub rejected: usize,
    pub wall_s: f64,
    /// Whether the preconditioner was factorized for this step's (last) linear solve, or kept
    /// from the step before ([`REUSE_SHIFT`]).
    pub factorized: bool,
    /// Mobility applications so far (the whole solve's, up to this step).
    pub applications: usize,
}

impl NewtonRecord {
    pub const CSV_HEADER: &'static str =
        "iter,residual,gmres_iters,gmres_rel,dt,step,lambda,l,rejected,wall_s,factorized,applications";
    pub fn csv_row(&self) -> String {
        use crate::io::csv::num;
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            self.iter,
            num(self.residual),
            self.gmres_iters,
            num(self.gmres_rel),
            num(self.dt),
            num(self.step),
            num(self.lambda),
            num(self.l),
            self.rejected,
            num(self.wall_s),
            u8::from(self.factorized),
            self.applications
        )
    }
}

/// The result of a steady solve.
#[derive(Clone, Debug)]
pub struct SteadyResult {
    pub x: Vec<Vec3>,
    pub converged: bool,
    /// Why it stopped.
    pub reason: String,
    pub residual: f64,
    pub lambda: f64,
    /// Mean velocity along the flow's neutral axes (a steady shape drifting along `y` in planar
    /// extension; zero for a steady state on the symmetry plane).
    pub drift: Vec3,
    pub history: Vec<NewtonRecord>,
    /// Mobility applications (residuals and Jacobian products).
    pub mobility_applications: usize,
    pub gmres_iterations: usize,
    /// What the preconditioner's factorizations reused ([`SparseLuPrecond::refactor`]).
    pub factorizations: ReuseStats,
}

/// The pseudo-transient Newton operator's first block `a I - J` on mean-free displacements
/// (`J` the sheet's Jacobian at `lp`): the `A` of the bordered operator
/// `[[a I - J, -t], [t^T, 0]]` ([`newton_operator`]).
pub struct ShiftedJacobian<'a> {
    sys: RefCell<&'a mut System>,
    lp: &'a LinPoint,
    /// The shift `a` (`1/dt`; 0 for pure Newton).
    pub a: f64,
    scratch: RefCell<JvpScratch>,
    applications: Cell<usize>,
    w: RefCell<Vec<Vec3>>,
    jw: RefCell<Vec<Vec3>>,
}

impl<'a> ShiftedJacobian<'a> {
    /// `a I - J` at `lp`.
    pub fn new(sys: &'a mut System, lp: &'a LinPoint, a: f64) -> Self {
        let n = lp.x.len();
        ShiftedJacobian {
            sys: RefCell::new(sys),
            lp,
            a,
            scratch: RefCell::new(JvpScratch::default()),
            applications: Cell::new(0),
            w: RefCell::new(vec![[0.0; 3]; n]),
            jw: RefCell::new(vec![[0.0; 3]; n]),
        }
    }

    /// Mobility applications so far (two per product: the one-sided difference).
    pub fn applications(&self) -> usize {
        self.applications.get()
    }
}

impl LinOp for ShiftedJacobian<'_> {
    type Error = SimError;
    fn dim(&self) -> usize {
        3 * self.lp.x.len()
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        let (mut w, mut jw) = (self.w.borrow_mut(), self.jw.borrow_mut());
        w.as_flattened_mut().copy_from_slice(x);
        self.sys.borrow_mut().jvp(self.lp, &w, &mut jw, &mut self.scratch.borrow_mut())?;
        self.applications.set(self.applications.get() + 2);
        for ((yi, wi), ji) in y.iter_mut().zip(w.as_flattened()).zip(jw.as_flattened()) {
            *yi = self.a * wi - ji;
        }
        Ok(())
    }
}

impl Subspace for ShiftedJacobian<'_> {
    fn project(&self, v: &mut [f64]) {
        project_mean_free(v);
    }
}

/// The bordered (pseudo-transient) Newton operator `[[a I - J, -t], [t^T, 0]]` on mean-free
/// displacements (no border without a phase vector `t`).
pub fn newton_operator<'a>(
    sys: &'a mut System,
    lp: &'a LinPoint,
    t: Option<&[f64]>,
    a: f64,
) -> Bordered<ShiftedJacobian<'a>> {
    let op = Bordered::new(ShiftedJacobian::new(sys, lp, a));
    match t {
        Some(t) => op.border(t.iter().map(|v| -v).collect(), t.to_vec(), 1.0, vec![0.0], vec![]),
        None => op,
    }
}

/// The sparse LU preconditioner with the mean-free projection before and after each solve: the
/// inner solve of the bordered preconditioner ([`BorderedPrecond`]).
pub struct MeanFreeLu(pub SparseLuPrecond);

impl InnerSolve for MeanFreeLu {
    fn solve_in_place(&mut self, v: &mut [f64]) {
        project_mean_free(v);
        self.0.solve_in_place(v);
        project_mean_free(v);
    }
}

/// The residual of the shape problem `[P_c G + lam t; t.(x - x_ref)]`, its relative norm, and
/// the mean of `G` (the rigid translation velocity).
pub struct Residual {
    pub lp: LinPoint,
    /// Flat `P_c G + lam t` (`3 N`), plus the phase row when bordered.
    pub r: Vec<f64>,
    pub rel: f64,
    /// Mean node velocity `mean_i G_i(x)`.
    pub mean: Vec3,
}

/// Evaluate the shape residual.
pub fn residual(
    sys: &mut System,
    x: &[Vec3],
    lam: f64,
    t: Option<&[f64]>,
    x_ref: &[Vec3],
) -> Result<Residual, SimError> {
    let lp = sys.linearize(x)?;
    Ok(residual_at(sys.flow(), lp, lam, t, x_ref))
}

/// The shape residual of [`residual`] from the linearization point `lp` (no mobility application).
fn residual_at(flow: &Flow, lp: LinPoint, lam: f64, t: Option<&[f64]>, x_ref: &[Vec3]) -> Residual {
    let x = &lp.x;
    let n3 = 3 * x.len();
    let mut r = Vec::with_capacity(n3 + 1);
    r.extend_from_slice(lp.g.as_flattened());
    let mean = centroid(&lp.g);
    project_mean_free(&mut r);
    let mut vnorm2 = 0.0;
    for p in x {
        let v = flow.velocity(*p);
        vnorm2 += v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    }
    if let Some(t) = t {
        for i in 0..n3 {
            r[i] += lam * t[i];
        }
        let xf = x.as_flattened();
        let xr = x_ref.as_flattened();
        let mut phi = 0.0;
        for i in 0..n3 {
            phi += t[i] * (xf[i] - xr[i]);
        }
        r.push(phi);
    }
    let rel = norm(&r[..n3]) / vnorm2.sqrt().max(1e-300);
    Residual { lp, r, rel, mean }
}

impl Residual {
    /// The residual of the state rigidly translated by `c`, without a mobility application:
    /// `G(x + c) = G(x) + L c` (the forces and `M F` depend on position differences only, the
    /// imposed flow is linear). Exact up to round-off for the direct sum, whose `M(x + c) F` and
    /// `M(x) F` differ only by the round-off of the shifted differences `(x_i + c) - (x_j + c)`;
    /// not for the FMM (its tree, and so its error, moves with the points): see
    /// [`Mobility::direct_kernel`](crate::model::mobility::Mobility::direct_kernel).
    pub fn translated(mut self, flow: &Flow, c: Vec3, lam: f64, t: Option<&[f64]>, x_ref: &[Vec3]) -> Residual {
        let l = flow.gradient();
        let lc = [0, 1, 2].map(|q| l[q][0] * c[0] + l[q][1] * c[1] + l[q][2] * c[2]);
        for (p, g) in self.lp.x.iter_mut().zip(self.lp.g.iter_mut()) {
            for q in 0..3 {
                p[q] += c[q];
                g[q] += lc[q];
            }
        }
        residual_at(flow, self.lp, lam, t, x_ref)
    }
}

/// The exact rigid shift that stops the mean motion along the flow's stretched and compressed
/// axes: `G(x + c) = G(x) + L c`, so `c_k = -mean(G)_k / L_kk` where `L_kk != 0` (the flows here
/// have diagonal `L`). Returns the shift and the residual mean velocity along neutral axes.
pub fn pinning_shift(flow: &Flow, mean: Vec3) -> (Vec3, Vec3) {
    let l = flow.gradient();
    let mut c = [0.0; 3];
    let mut drift = [0.0; 3];
    for k in 0..3 {
        if l[k][k] != 0.0 {
            c[k] = -mean[k] / l[k][k];
        } else {
            drift[k] = mean[k];
        }
    }
    (c, drift)
}

/// Find a steady state from `x0` (see the module docs). `on_iter` sees each accepted step.
pub fn solve_steady(
    sys: &mut System,
    x0: &[Vec3],
    phase: Phase,
    opts: &SteadyOptions,
    on_iter: &mut dyn FnMut(&NewtonRecord),
) -> Result<SteadyResult, SimError> {
    let mut r = solve_steady_inner(sys, x0, phase, opts, on_iter)?;
    // with the direct sum the last residual's mean is the drift's ([`Residual::translated`]);
    // the FMM's is evaluated at the final state
    if sys.mobility().direct_kernel(r.x.len()).is_none() {
        if let Ok(lp) = sys.linearize(&r.x) {
            r.drift = pinning_shift(sys.flow(), centroid(&lp.g)).1;
            r.mobility_applications += 1;
        }
    }
    Ok(r)
}

/// The iterate of the steady solve and what it has spent.
struct Iterate<'o> {
    opts: &'o SteadyOptions,
    /// The phase condition's vector and section.
    t: Option<Vec<f64>>,
    x_ref: Vec<Vec3>,
    x: Vec<Vec3>,
    lam: f64,
    res: Residual,
    applications: usize,
    gmres_total: usize,
    history: Vec<NewtonRecord>,
    /// The preconditioner of the last linear step, kept for the next ([`Reuse`]).
    pc_kept: Option<SparseLuPrecond>,
    reuse: Reuse,
    fact: ReuseStats,
    /// Whether the mobility is the exact direct sum: then a rigid translation's residual follows
    /// without a mobility application ([`Residual::translated`]), and GMRES trusts its residual
    /// estimate ([`gmres_linear`]).
    direct: bool,
    flow: Flow,
    wall: Instant,
}

/// Where the kept preconditioner stands ([`REUSE_SHIFT`], [`REFACTOR_ITERATIONS`]).
#[derive(Clone, Copy, Debug, Default)]
struct Reuse {
    /// The shift `a` it was factorized with.
    a: f64,
    /// GMRES iterations per decade of residual reduction in the solve right after that
    /// factorization.
    rate: f64,
    /// The iterations spent on it beyond that rate since, summed over the solves.
    excess: f64,
    /// Whether the next step must refactorize.
    stale: bool,
}

/// The preconditioner's factorization (local LU, coarse LU, the stiffness assembly behind them)
/// is kept for the next Newton step, not refactorized at its state, where the shift `a = 1/dt`
/// moved by at most `REUSE_SHIFT |L|` since the factorization (`|L|` the largest entry of the
/// imposed velocity gradient, at least 1) and the last solve on it was not slow
/// ([`REFACTOR_ITERATIONS`]). The Jacobian's slow relaxation rates are of order `|L|` (the slowest
/// in-plane one of the disc at Ca 0.3: 0.745, validation/newton), so such a shift change
/// perturbs the preconditioned operator `P(a_f)^-1 (a I - J)` by at most a few percent there; in
/// the late pseudo-transient steps (`dt >= 20`) and the Newton steps the state moves little. So
/// the early steps, where `dt` grows from 0.3 by up to 10x a step, refactorize each time, and
/// the late ones share one factorization. Measured: validation/newton/README.md, "Steady states
/// fast".
pub const REUSE_SHIFT: f64 = 0.05;

/// The kept factorization is refactorized ([`REUSE_SHIFT`]) once the linear solves on it have
/// needed this many GMRES iterations more, in all, than the solve right after the
/// factorization needed per decade of residual reduction (a "rent or buy" rule: a factorization
/// costs about as much as this many iterations); or right after a solve on it that did not
/// converge.
pub const REFACTOR_ITERATIONS: f64 = 10.0;

/// The decades of relative residual reduction of a GMRES solve (at least 0.1).
fn decades(st: &GmresStats) -> f64 {
    (-st.rel_res.max(1e-300).log10()).max(0.1)
}

impl<'o> Iterate<'o> {
    /// The first iterate: `x0` pinned to the stagnation point, its residual recorded as step 0.
    fn start(sys: &mut System, x0: &[Vec3], phase: Phase, opts: &'o SteadyOptions) -> Result<Iterate<'o>, SimError> {
        let wall = Instant::now();
        let x_ref = x0.to_vec();
        let t = phase.border(&x_ref);
        let mut x = x0.to_vec();
        let lam = 0.0;
        let mut applications = 1;
        let direct = sys.mobility().direct_kernel(x.len()).is_some();
        let mut res = residual(sys, &x, lam, t.as_deref(), &x_ref)?;
        let (c0, _) = pinning_shift(sys.flow(), res.mean);
        if c0 != [0.0; 3] {
            shift(&mut x, c0);
            if direct {
                res = res.translated(sys.flow(), c0, lam, t.as_deref(), &x_ref);
            } else {
                res = residual(sys, &x, lam, t.as_deref(), &x_ref)?;
                applications += 1;
            }
        }
        let rec0 = NewtonRecord {
            iter: 0,
            residual: res.rel,
            dt: 0.0,
            l: extent(&x, opts.axis),
            wall_s: wall.elapsed().as_secs_f64(),
            applications,
            ..Default::default()
        };
        Ok(Iterate {
            opts,
            t,
            x_ref,
            x,
            lam,
            res,
            applications,
            gmres_total: 0,
            history: vec![rec0],
            pc_kept: None,
            reuse: Reuse::default(),
            fact: ReuseStats::default(),
            direct,
            flow: *sys.flow(),
            wall,
        })
    }

    /// The result as it stands.
    fn finish(self, converged: bool, reason: String) -> SteadyResult {
        SteadyResult {
            x: self.x,
            converged,
            reason,
            residual: self.res.rel,
            lambda: self.lam,
            drift: if self.direct { pinning_shift(&self.flow, self.res.mean).1 } else { [0.0; 3] },
            history: self.history,
            mobility_applications: self.applications,
            gmres_iterations: self.gmres_total,
            factorizations: self.fact,
        }
    }

    /// The bordered linear step `[[a I - J, -t], [t^T, 0]] dz = R` by GMRES to the inexact
    /// Newton tolerance (module docs), the preconditioner refactorized at the iterate or kept
    /// from the last step ([`REUSE_SHIFT`]). Returns also whether it was factorized here.
    fn linear_step(&mut self, sys: &mut System, a: f64) -> Result<(Vec<f64>, GmresStats, bool), SimError> {
        let opts = self.opts;
        let x = &self.x;
        let lnorm = sys.flow().gradient().iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        let keep = opts.reuse_factorization && !self.reuse.stale && (a - self.reuse.a).abs() <= REUSE_SHIFT * lnorm;
        let factorized = !(keep && self.pc_kept.is_some());
        let pc = match self.pc_kept.take() {
            Some(mut pc) if keep => {
                pc.reuse.kept += 1;
                Ok(pc)
            }
            Some(mut pc) => pc.refactor(sys, x, opts.m0, a).map(|_| pc),
            None => match opts.local {
                Some(local) => SparseLuPrecond::with_local(sys, x, opts.m0, a, local),
                None => SparseLuPrecond::new(sys, x, opts.m0, a),
            }
            .map(|pc| pc.with_coarse(opts.coarse.as_ref(), sys, x, a, true)),
        }?;
        let eta = (0.01 * self.res.rel.sqrt()).clamp(1e-4, 1e-2);
        let gopts = GmresOpts { restart: opts.restart, max_iter: opts.max_krylov, rtol: eta, atol: 0.0 };
        let mut dz = vec![0.0; 3 * x.len() + usize::from(self.t.is_some())];
        let (st, apps, pc) = {
            let op = newton_operator(sys, &self.res.lp, self.t.as_deref(), a);
            let mut bp = BorderedPrecond::of(MeanFreeLu(pc), &op);
            // the direct sum's product is linear to ~1e-8 (the one-sided difference), far below
            // the forcing term (>= 1e-4): GMRES's residual estimate is then as good as the true
            // residual, and the new state's residual checks the step anyway
            let st = if self.direct {
                gmres_linear(&op, &mut bp, &self.res.r, &mut dz, &gopts)?
            } else {
                gmres(&op, &mut bp, &self.res.r, &mut dz, &gopts)?
            };
            (st, op.inner.applications(), bp.inner.0)
        };
        if factorized {
            self.reuse = Reuse { a, rate: st.iters as f64 / decades(&st), excess: 0.0, stale: false };
        } else {
            self.reuse.excess += (st.iters as f64 - self.reuse.rate * decades(&st)).max(0.0);
            self.reuse.stale = !st.converged || self.reuse.excess >= REFACTOR_ITERATIONS;
        }
        self.fact = pc.reuse;
        self.pc_kept = Some(pc);
        self.applications += apps;
        self.gmres_total += st.iters;
        Ok((dz, st, factorized))
    }

    /// Try the update `dz` (with backtracking when it is a pure Newton step): the new state,
    /// drift, residual and step fraction, or `None` where every trial made an element invalid
    /// or raised the residual too much.
    #[allow(clippy::type_complexity)]
    fn try_update(
        &mut self,
        sys: &mut System,
        dz: &[f64],
        newton: bool,
    ) -> Result<Option<(Vec<Vec3>, f64, Residual, f64)>, SimError> {
        let n3 = 3 * self.x.len();
        let t = self.t.as_deref();
        let mut alpha = 1.0;
        for _ in 0..if newton { 4 } else { 1 } {
            let mut xn = self.x.clone();
            for (i, p) in xn.iter_mut().enumerate() {
                for k in 0..3 {
                    p[k] += alpha * dz[3 * i + k];
                }
            }
            let lamn = if t.is_some() { self.lam + alpha * dz[n3] } else { 0.0 };
            match residual(sys, &xn, lamn, t, &self.x_ref) {
                Ok(rn) => {
                    self.applications += 1;
                    let grow = if newton { 1.0 } else { REJECT_GROWTH };
                    if rn.rel.is_finite() && rn.rel <= grow * self.res.rel {
                        return Ok(Some((xn, lamn, rn, alpha)));
                    }
                }
                Err(e) if e.is_recoverable() => {}
                Err(e) => return Err(e),
            }
            alpha *= 0.5;
        }
        Ok(None)
    }

    /// Take an accepted update, its translation pinned exactly (the shape residual does not
    /// change).
    fn accept(&mut self, sys: &mut System, mut xn: Vec<Vec3>, lamn: f64, mut rn: Residual) -> Result<(), SimError> {
        let (c, _) = pinning_shift(sys.flow(), rn.mean);
        if c != [0.0; 3] {
            shift(&mut xn, c);
            if self.direct {
                rn = rn.translated(sys.flow(), c, lamn, self.t.as_deref(), &self.x_ref);
            } else {
                rn = residual(sys, &xn, lamn, self.t.as_deref(), &self.x_ref)?;
                self.applications += 1;
            }
        }
        self.x = xn;
        self.lam = lamn;
        self.res = rn;
        Ok(())
    }
}

/// The pseudo-time step: switched evolution relaxation, and the switch to pure Newton (module
/// docs).
struct PseudoTime {
    dt: f64,
    rel_prev: f64,
    /// Consecutive rising residuals.
    rising: usize,
    /// The residual to halve, and the steps spent without halving it.
    rel_mark: f64,
    stagnant: usize,
}

impl PseudoTime {
    fn new(dt0: f64, rel: f64) -> PseudoTime {
        PseudoTime { dt: dt0, rel_prev: rel, rising: 0, rel_mark: rel, stagnant: 0 }
    }

    /// After an accepted step to the relative residual `rel`.
    fn accepted(&mut self, rel: f64, newton: bool, opts: &SteadyOptions) {
        let ratio = (self.rel_prev / rel).powi(SER_EXPONENT).clamp(0.25, 10.0);
        self.rising = if rel > self.rel_prev { self.rising + 1 } else { 0 };
        if rel <= 0.5 * self.rel_mark {
            (self.rel_mark, self.stagnant) = (rel, 0);
        } else {
            self.stagnant += 1;
        }
        let to_newton = rel <= opts.newton_switch
            || (self.rising >= RISING_STEPS && rel < 1e-3)
            || (self.stagnant >= STAGNANT_STEPS && rel < STAGNANT_BELOW);
        self.dt = if newton {
            self.dt
        } else if to_newton {
            opts.dt_newton
        } else {
            self.dt * ratio
        };
        self.rel_prev = rel;
    }

    /// After a rejected step at the relative residual `rel` (`rejected` in a row): whether to
    /// go on.
    fn rejected(&mut self, rel: f64, newton: bool, opts: &SteadyOptions, rejected: usize) -> bool {
        if newton {
            // a failed hand-over to Newton: pseudo-time gets STAGNANT_STEPS more steps before
            // the next one
            (self.rel_mark, self.stagnant) = (rel, 0);
        }
        self.dt = if newton { opts.dt_newton.min(1e3) } else { self.dt * 0.25 };
        !(rejected > 12 || self.dt < 1e-10)
    }
}

fn solve_steady_inner(
    sys: &mut System,
    x0: &[Vec3],
    phase: Phase,
    opts: &SteadyOptions,
    on_iter: &mut dyn FnMut(&NewtonRecord),
) -> Result<SteadyResult, SimError> {
    let mut it = Iterate::start(sys, x0, phase, opts)?;
    on_iter(&it.history[0]);
    if it.res.rel <= opts.tol {
        let reason = format!("converged: relative residual {:.3e} <= {:.1e}", it.res.rel, opts.tol);
        return Ok(it.finish(true, reason));
    }
    let n3 = 3 * x0.len();
    let mut pt = PseudoTime::new(opts.dt0, it.res.rel);
    for iter in 1..=opts.max_iter {
        let sig = opts.interrupt.as_ref().map_or(0, |f| f.load(std::sync::atomic::Ordering::SeqCst));
        if sig != 0 {
            let reason =
                format!("interrupted by signal {sig} after {} steps (relative residual {:.3e})", iter - 1, it.res.rel);
            return Ok(it.finish(false, reason));
        }
        let mut rejected = 0usize;
        loop {
            let newton = pt.dt >= opts.dt_newton;
            let a = if newton { 0.0 } else { 1.0 / pt.dt };
            let (dz, st, factorized) = it.linear_step(sys, a)?;
            match it.try_update(sys, &dz, newton)? {
                Some((xn, lamn, rn, alpha)) => {
                    let step = dz[..n3].iter().fold(0.0f64, |m, v| m.max(v.abs())) * alpha;
                    it.accept(sys, xn, lamn, rn)?;
                    let rec = NewtonRecord {
                        iter,
                        residual: it.res.rel,
                        gmres_iters: st.iters,
                        gmres_rel: st.rel_res,
                        dt: if newton { f64::INFINITY } else { pt.dt },
                        step,
                        lambda: it.lam,
                        l: extent(&it.x, opts.axis),
                        rejected,
                        wall_s: it.wall.elapsed().as_secs_f64(),
                        factorized,
                        applications: it.applications,
                    };
                    on_iter(&rec);
                    it.history.push(rec);
                    pt.accepted(it.res.rel, newton, opts);
                    break;
                }
                None => {
                    rejected += 1;
                    if !pt.rejected(it.res.rel, newton, opts, rejected) {
                        let reason = format!(
                            "no progress: {rejected} rejected steps at iteration {iter} (relative residual {:.3e})",
                            it.res.rel
                        );
                        return Ok(it.finish(false, reason));
                    }
                }
            }
        }
        let l = extent(&it.x, opts.axis);
        if l > opts.max_stretch * opts.l_rest {
            let reason = format!(
                "no steady state: the sheet stretched to l = {l:.4} > max_stretch * l_rest = {:.4} (Ca above the critical value?)",
                opts.max_stretch * opts.l_rest
            );
            return Ok(it.finish(false, reason));
        }
        if it.res.rel <= opts.tol {
            let reason = format!("converged: relative residual {:.3e} <= {:.1e} in {iter} steps", it.res.rel, opts.tol);
            return Ok(it.finish(true, reason));
        }
    }
    let reason = format!("no convergence in {} steps (relative residual {:.3e})", opts.max_iter, it.res.rel);
    Ok(it.finish(false, reason))
}
