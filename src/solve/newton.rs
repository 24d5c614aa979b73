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

use super::coarse::CoarseSpace;
use super::eigs::project_mean_free;
use super::jacobian::{JvpScratch, LinPoint};
use super::krylov::{dot, gmres, norm, GmresOpts, LinOp, Precond};
use super::precond::{LocalPart, ReuseStats, SparseLuPrecond};
use crate::model::flow::{Flow, FlowKind};
use crate::model::system::{SimError, System};
use crate::Vec3;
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
    pub fn for_flow(flow: &Flow) -> Result<Phase, String> {
        match flow.kind {
            FlowKind::Planar => Ok(Phase::TranslateY),
            FlowKind::Biaxial | FlowKind::Uniaxial => Ok(Phase::RotateZ),
            FlowKind::Shear => Err("simple shear has no steady states for a free sheet (it rotates: vorticity); steady/continue need an extensional flow".into()),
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
    /// The coarse-mesh correction of the preconditioner ([`super::coarse`]), if any.
    pub coarse: Option<Arc<CoarseSpace>>,
    /// The preconditioner's local part; `None`: [`LocalPart::default_for`] the system.
    pub local: Option<LocalPart>,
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
}

impl NewtonRecord {
    pub const CSV_HEADER: &'static str = "iter,residual,gmres_iters,gmres_rel,dt,step,lambda,l,rejected,wall_s";
    pub fn csv_row(&self) -> String {
        use crate::io::csv::num;
        format!(
            "{},{},{},{},{},{},{},{},{},{}",
            self.iter,
            num(self.residual),
            self.gmres_iters,
            num(self.gmres_rel),
            num(self.dt),
            num(self.step),
            num(self.lambda),
            num(self.l),
            self.rejected,
            num(self.wall_s)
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

/// The bordered (pseudo-transient) Newton operator `[[a I - J, -t], [t^T, 0]]`.
pub struct BorderedJacobian<'a> {
    pub sys: &'a mut System,
    pub lp: &'a LinPoint,
    pub t: Option<&'a [f64]>,
    pub a: f64,
    pub scratch: JvpScratch,
    pub applications: usize,
    w: Vec<Vec3>,
    jw: Vec<Vec3>,
}

impl<'a> BorderedJacobian<'a> {
    pub fn new(sys: &'a mut System, lp: &'a LinPoint, t: Option<&'a [f64]>, a: f64) -> Self {
        let n = lp.x.len();
        BorderedJacobian {
            sys,
            lp,
            t,
            a,
            scratch: JvpScratch::default(),
            applications: 0,
            w: vec![[0.0; 3]; n],
            jw: vec![[0.0; 3]; n],
        }
    }
}

impl LinOp for BorderedJacobian<'_> {
    fn dim(&self) -> usize {
        3 * self.lp.x.len() + usize::from(self.t.is_some())
    }
    fn apply(&mut self, x: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        let n3 = 3 * self.lp.x.len();
        self.w.as_flattened_mut().copy_from_slice(&x[..n3]);
        project_mean_free(self.w.as_flattened_mut());
        self.sys.jvp(self.lp, &self.w, &mut self.jw, &mut self.scratch)?;
        self.applications += 2;
        let jw = self.jw.as_flattened();
        let wf = self.w.as_flattened();
        for i in 0..n3 {
            y[i] = self.a * wf[i] - jw[i];
        }
        project_mean_free(&mut y[..n3]);
        if let Some(t) = self.t {
            let mu = x[n3];
            for i in 0..n3 {
                y[i] -= t[i] * mu;
            }
            y[n3] = dot(t, &x[..n3]);
        }
        Ok(())
    }
}

/// The bordered preconditioner: `P^-1` of `[[P, -t], [t^T, 0]]` by block elimination.
pub struct BorderedPrecond<'a> {
    pub p: SparseLuPrecond,
    t: Option<&'a [f64]>,
    /// `P^-1 t` and `t . P^-1 t`.
    pt: Vec<f64>,
    tpt: f64,
}

impl<'a> BorderedPrecond<'a> {
    pub fn new(mut p: SparseLuPrecond, t: Option<&'a [f64]>) -> Self {
        let (pt, tpt) = match t {
            Some(t) => {
                let mut w = t.to_vec();
                p.solve_in_place(&mut w);
                project_mean_free(&mut w);
                let s = dot(t, &w);
                (w, s)
            }
            None => (Vec::new(), 0.0),
        };
        BorderedPrecond { p, t, pt, tpt }
    }
}

impl Precond for BorderedPrecond<'_> {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        let n3 = self.p.dim();
        z[..n3].copy_from_slice(&r[..n3]);
        project_mean_free(&mut z[..n3]);
        self.p.solve_in_place(&mut z[..n3]);
        project_mean_free(&mut z[..n3]);
        if let Some(t) = self.t {
            // [[P, -t], [t^T, 0]] [z; mu] = [r; s]: z = P^-1 r + mu P^-1 t, t.z = s
            let s = r[n3];
            let mu = if self.tpt != 0.0 { (s - dot(t, &z[..n3])) / self.tpt } else { 0.0 };
            for i in 0..n3 {
                z[i] += mu * self.pt[i];
            }
            z[n3] = mu;
        }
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
    let n3 = 3 * x.len();
    let mut r = Vec::with_capacity(n3 + 1);
    r.extend_from_slice(lp.g.as_flattened());
    let mean = centroid(&lp.g);
    project_mean_free(&mut r);
    let mut vnorm2 = 0.0;
    for p in x {
        let v = sys.flow().velocity(*p);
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
    Ok(Residual { lp, r, rel, mean })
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
    let mut fact = ReuseStats::default();
    let mut r = solve_steady_inner(sys, x0, phase, opts, on_iter, &mut fact)?;
    r.factorizations = fact;
    if let Ok(lp) = sys.linearize(&r.x) {
        r.drift = pinning_shift(sys.flow(), centroid(&lp.g)).1;
        r.mobility_applications += 1;
    }
    Ok(r)
}

fn solve_steady_inner(
    sys: &mut System,
    x0: &[Vec3],
    phase: Phase,
    opts: &SteadyOptions,
    on_iter: &mut dyn FnMut(&NewtonRecord),
    fact: &mut ReuseStats,
) -> Result<SteadyResult, SimError> {
    let wall = Instant::now();
    let n = x0.len();
    let n3 = 3 * n;
    let x_ref = x0.to_vec();
    let t_vec = phase.border(&x_ref);
    let t = t_vec.as_deref();
    let mut x = x0.to_vec();
    let flow = *sys.flow();
    let mut lam = 0.0;
    let mut applications = 0usize;
    let mut gmres_total = 0usize;
    let mut res = residual(sys, &x, lam, t, &x_ref)?;
    applications += 1;
    let (c0, _) = pinning_shift(&flow, res.mean);
    if c0 != [0.0; 3] {
        shift(&mut x, c0);
        res = residual(sys, &x, lam, t, &x_ref)?;
        applications += 1;
    }
    let mut history = Vec::new();
    let mut dt = opts.dt0;
    #[allow(clippy::too_many_arguments)]
    fn out(
        converged: bool,
        reason: String,
        x: Vec<Vec3>,
        rel: f64,
        lam: f64,
        history: Vec<NewtonRecord>,
        apps: usize,
        gm: usize,
    ) -> Result<SteadyResult, SimError> {
        Ok(SteadyResult {
            x,
            converged,
            reason,
            residual: rel,
            lambda: lam,
            drift: [0.0; 3],
            history,
            mobility_applications: apps,
            gmres_iterations: gm,
            factorizations: ReuseStats::default(),
        })
    }
    let rec0 = NewtonRecord {
        iter: 0,
        residual: res.rel,
        dt: 0.0,
        l: extent(&x, opts.axis),
        wall_s: wall.elapsed().as_secs_f64(),
        ..Default::default()
    };
    on_iter(&rec0);
    history.push(rec0);
    if res.rel <= opts.tol {
        return out(
            true,
            format!("converged: relative residual {:.3e} <= {:.1e}", res.rel, opts.tol),
            x,
            res.rel,
            lam,
            history,
            applications,
            gmres_total,
        );
    }
    let mut rel_prev = res.rel;
    let mut rising = 0usize;
    // the residual to halve, and the steps spent without halving it
    let (mut rel_mark, mut stagnant) = (res.rel, 0usize);
    // the preconditioner, refactorized at each step on its kept pattern and symbolic LU
    let mut pc_kept: Option<SparseLuPrecond> = None;
    for iter in 1..=opts.max_iter {
        let sig = opts.interrupt.as_ref().map_or(0, |f| f.load(std::sync::atomic::Ordering::SeqCst));
        if sig != 0 {
            return out(
                false,
                format!("interrupted by signal {sig} after {} steps (relative residual {:.3e})", iter - 1, res.rel),
                x,
                res.rel,
                lam,
                history,
                applications,
                gmres_total,
            );
        }
        let mut rejected = 0usize;
        loop {
            let newton = dt >= opts.dt_newton;
            let a = if newton { 0.0 } else { 1.0 / dt };
            let pc = match pc_kept.take() {
                Some(mut pc) => pc.refactor(sys, &x, opts.m0, a).map(|_| pc),
                None => match opts.local {
                    Some(local) => SparseLuPrecond::with_local(sys, &x, opts.m0, a, local),
                    None => SparseLuPrecond::new(sys, &x, opts.m0, a),
                }
                .map(|pc| pc.with_coarse(opts.coarse.as_ref(), sys, &x, a, true)),
            }
            .map_err(|e| SimError::Mesh(crate::model::mesh::MeshError::Invalid(e.to_string())))?;
            let mut bp = BorderedPrecond::new(pc, t);
            let eta = (0.01 * res.rel.sqrt()).clamp(1e-4, 1e-2);
            let gopts = GmresOpts { restart: opts.restart, max_iter: opts.max_krylov, rtol: eta, atol: 0.0 };
            let mut dz = vec![0.0; n3 + usize::from(t.is_some())];
            let (st, apps) = {
                let mut op = BorderedJacobian::new(sys, &res.lp, t, a);
                let st = gmres(&mut op, &mut bp, &res.r, &mut dz, &gopts)?;
                (st, op.applications)
            };
            *fact = bp.p.reuse;
            pc_kept = Some(bp.p);
            applications += apps;
            gmres_total += st.iters;
            // try the step (with backtracking when it is a pure Newton step)
            let mut alpha = 1.0;
            let mut accepted = None;
            for _ in 0..if newton { 4 } else { 1 } {
                let mut xn = x.clone();
                for i in 0..n {
                    for k in 0..3 {
                        xn[i][k] += alpha * dz[3 * i + k];
                    }
                }
                let lamn = if t.is_some() { lam + alpha * dz[n3] } else { 0.0 };
                match residual(sys, &xn, lamn, t, &x_ref) {
                    Ok(rn) => {
                        applications += 1;
                        let grow = if newton { 1.0 } else { REJECT_GROWTH };
                        if rn.rel.is_finite() && rn.rel <= grow * res.rel {
                            accepted = Some((xn, lamn, rn));
                            break;
                        }
                    }
                    Err(e) if e.is_recoverable() => {}
                    Err(e) => return Err(e),
                }
                alpha *= 0.5;
            }
            match accepted {
                Some((mut xn, lamn, mut rn)) => {
                    let step = dz[..n3].iter().fold(0.0f64, |m, v| m.max(v.abs())) * alpha;
                    // pin the translation exactly (the shape residual does not change)
                    let (c, _) = pinning_shift(&flow, rn.mean);
                    if c != [0.0; 3] {
                        shift(&mut xn, c);
                        rn = residual(sys, &xn, lamn, t, &x_ref)?;
                        applications += 1;
                    }
                    x = xn;
                    lam = lamn;
                    res = rn;
                    let rec = NewtonRecord {
                        iter,
                        residual: res.rel,
                        gmres_iters: st.iters,
                        gmres_rel: st.rel_res,
                        dt: if newton { f64::INFINITY } else { dt },
                        step,
                        lambda: lam,
                        l: extent(&x, opts.axis),
                        rejected,
                        wall_s: wall.elapsed().as_secs_f64(),
                    };
                    on_iter(&rec);
                    history.push(rec);
                    // switched evolution relaxation, and the switch to Newton
                    let ratio = (rel_prev / res.rel).powi(SER_EXPONENT).clamp(0.25, 10.0);
                    rising = if res.rel > rel_prev { rising + 1 } else { 0 };
                    if res.rel <= 0.5 * rel_mark {
                        (rel_mark, stagnant) = (res.rel, 0);
                    } else {
                        stagnant += 1;
                    }
                    let to_newton = res.rel <= opts.newton_switch
                        || (rising >= RISING_STEPS && res.rel < 1e-3)
                        || (stagnant >= STAGNANT_STEPS && res.rel < STAGNANT_BELOW);
                    dt = if newton {
                        dt
                    } else if to_newton {
                        opts.dt_newton
                    } else {
                        dt * ratio
                    };
                    rel_prev = res.rel;
                    break;
                }
                None => {
                    rejected += 1;
                    if newton {
                        // a failed hand-over to Newton: pseudo-time gets STAGNANT_STEPS more
                        // steps before the next one
                        (rel_mark, stagnant) = (res.rel, 0);
                    }
                    dt = if newton { opts.dt_newton.min(1e3) } else { dt * 0.25 };
                    if rejected > 12 || dt < 1e-10 {
                        return out(
                            false,
                            format!(
                                "no progress: {rejected} rejected steps at iteration {iter} (relative residual {:.3e})",
                                res.rel
                            ),
                            x,
                            res.rel,
                            lam,
                            history,
                            applications,
                            gmres_total,
                        );
                    }
                }
            }
        }
        let l = extent(&x, opts.axis);
        if l > opts.max_stretch * opts.l_rest {
            return out(false, format!("no steady state: the sheet stretched to l = {l:.4} > max_stretch * l_rest = {:.4} (Ca above the critical value?)", opts.max_stretch * opts.l_rest), x, res.rel, lam, history, applications, gmres_total);
        }
        if res.rel <= opts.tol {
            return out(
                true,
                format!("converged: relative residual {:.3e} <= {:.1e} in {iter} steps", res.rel, opts.tol),
                x,
                res.rel,
                lam,
                history,
                applications,
                gmres_total,
            );
        }
    }
    out(
        false,
        format!("no convergence in {} steps (relative residual {:.3e})", opts.max_iter, res.rel),
        x,
        res.rel,
        lam,
        history,
        applications,
        gmres_total,
    )
}
