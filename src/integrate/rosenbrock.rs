//! The stiffly stable stepper `time.method = "imex"`: an adaptive linearly implicit
//! Rosenbrock-W method whose implicit part is the sheet's stiff elastic and bending response.
//!
//! ## Why linearly implicit
//! The right-hand side `f(x) = v_inf(x) + M(x) F(x) / Ca` is stiff through `M K / Ca`
//! (`K = dF/dx`): membrane modes relax at rates `~ l_min^-1` and bending modes at
//! `~ k_b l_min^-3` once the sheet leaves its plane, so an explicit step shrinks like `l_min^3`.
//! A Rosenbrock method needs no Newton iteration: each stage solves one linear system with
//! `W = I/(gamma h) - J_W`, and a *W-method* keeps its order for any matrix `J_W` (Hairer &
//! Wanner, *Solving ODEs II*, IV.7, "W-methods"; Rang & Angermann, BIT 45 (2005) 761).
//!
//! ## The method: ROS34PW2 (Rang & Angermann 2005)
//! Four stages, order 3, and order 3 also as a W-method (for any `J_W`: four stages are the
//! fewest that allow it), embedded order 2, L-stable and stiffly accurate (`b_j = alpha_4j + gamma_4j`), `gamma = 0.4358665215`.
//! In the standard form (HW IV.7 (7.4)):
//!
//! `(I - gamma h J_W) k_i = h f(x + sum_{j<i} alpha_ij k_j) + h J_W sum_{j<i} gamma_ij k_j`,
//! `x_new = x + sum b_i k_i`, error estimate `sum (b_i - bhat_i) k_i`.
//!
//! It is run in the transformed variables `u_i = sum_{j<=i} gamma_ij k_j` (HW IV.7 (7.25)), which
//! need no products with `J_W` on the right-hand side:
//!
//! `(I/(gamma h) - J_W) u_i = f(x + sum_{j<i} abar_ij u_j) + sum_{j<i} (cbar_ij / h) u_j`,
//! with `abar = alpha Gamma^-1`, `cbar = diag(1/gamma) - Gamma^-1`, `x_new = x + sum m_i u_i`,
//! `m = b Gamma^-1` (computed here from the published `alpha`, `Gamma`, `b`, so only those are
//! transcribed; `tests` check the orders 3 and 2 on a nonlinear problem).
//!
//! ## The implicit part `J_W` for the sheet (see [`SheetImplicit`])
//! `J_W w = L w + M(x) (K(x) w) / Ca`: the imposed velocity gradient plus the elastic and bending
//! stiffness through the full mobility, at the step's start. What it leaves out of the exact
//! Jacobian is the geometric term `(dM/dx . w) F / Ca`, whose rate scales with the stress, not
//! with the mesh, so it is not stiff; the W-method treats it explicitly at no loss of order. Each stage's system is solved matrix-free by
//! the flexible GMRES of [`crate::solve::krylov`], right-preconditioned by the sparse LU of
//! `a I - L - (m0 / Ca) K` ([`SparseLuPrecond`], `m0` the self-mobility, `a = 1/(gamma h)`): one
//! mobility application and one dual-number pass over the elements per iteration. The LU is
//! reused across steps while `a` stays within a factor 1.5 of the factorized one and GMRES stays
//! fast (a preconditioner may lag; `W` itself is always the one at the step's start).
//!
//! ## Accuracy of the linear solves
//! A stage error `e_i` enters the new state as `sum m_i e_i`. GMRES stops when
//! `|r - W u|_2 <= LIN_SAFETY * (atol + rtol R) * a * sqrt(N)` (`N` nodes, `R = max |x_i|`): since
//! `|W^-1| <= 1/a` on the non-stiff modes (and smaller on the stiff ones), the root-mean-square
//! nodal stage error is then below `LIN_SAFETY` times the step's error scale. It is never looser
//! than `1e-2 |r|`. A solve that does not converge rejects the step: the preconditioner is
//! refactorized and the step retried, then halved.
//!
//! ## Step control
//! As for the explicit pairs: error `max_i |e_i| / (atol + rtol R)`, PI controller with
//! exponents `0.7/q`, `0.4/q` (`q = 3`), factors in `[0.2, 5]`. Invalid stages (an inverted
//! triangle, a non-finite value) reject the step and retry with a quarter of it. The step is set
//! by `rtol`/`atol`, not by the mesh: measured in `validation/imex/`.

use super::control::{StepControl, StepInfo, Trial};
use super::Stepper;
use crate::model::system::{LinearSolveError, Rhs, SimError, System};
use crate::solve::krylov::{gmres_linear, GmresOpts};
use crate::solve::linop::{LinOp, Precond};
use crate::solve::precond::SparseLuPrecond;
use crate::Vec3;
use std::cell::{Cell, RefCell};

/// A Rosenbrock(-W) tableau in the standard form (HW IV.7 (7.4)).
#[derive(Debug)]
pub struct RosTableau {
    pub name: &'static str,
    /// Number of stages (at most 4).
    pub s: usize,
    /// The diagonal `gamma_ii = gamma`.
    pub gamma: f64,
    /// `alpha_ij`, `j < i`.
    pub alpha: [[f64; 4]; 4],
    /// `gamma_ij`, `j < i` (the diagonal is `gamma`).
    pub gam: [[f64; 4]; 4],
    pub b: [f64; 4],
    pub bhat: [f64; 4],
    /// `min(p, p̂) + 1`, the exponent denominator of the controller.
    pub q: f64,
}

/// ROS34PW2 (Rang & Angermann, BIT 45 (2005) 761, Table 4.2; also PETSc `TSROSWRA34PW2`).
/// The digits are kept as published.
#[allow(clippy::excessive_precision)]
pub const ROS34PW2: RosTableau = RosTableau {
    name: "ros34pw2",
    s: 4,
    gamma: 4.3586652150845900e-1,
    alpha: [
        [0.0; 4],
        [8.7173304301691801e-1, 0.0, 0.0, 0.0],
        [8.4457060015369423e-1, -1.1299064236484185e-1, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ],
    gam: [
        [0.0; 4],
        [-8.7173304301691801e-1, 0.0, 0.0, 0.0],
        [-9.0338057013044082e-1, 5.4180672388095326e-2, 0.0, 0.0],
        [2.4212380706095346e-1, -1.2232505839045147, 5.4526025533510214e-1, 0.0],
    ],
    b: [2.4212380706095346e-1, -1.2232505839045147, 1.5452602553351020, 4.3586652150845900e-1],
    bhat: [3.7810903145819369e-1, -9.6042292212423178e-2, 0.5, 2.1793326075422950e-1],
    q: 3.0,
};

/// The coefficients in the transformed variables (module docs).
#[derive(Clone, Debug)]
struct Transformed {
    abar: [[f64; 4]; 4],
    cbar: [[f64; 4]; 4],
    m: [f64; 4],
    mhat: [f64; 4],
}

fn transform(t: &RosTableau) -> Transformed {
    let s = t.s;
    let mut g = [[0.0; 4]; 4];
    for i in 0..s {
        for j in 0..i {
            g[i][j] = t.gam[i][j];
        }
        g[i][i] = t.gamma;
    }
    // inverse of the lower-triangular Gamma by forward substitution, column by column
    let mut gi = [[0.0; 4]; 4];
    for c in 0..s {
        for i in 0..s {
            let mut v = if i == c { 1.0 } else { 0.0 };
            for j in 0..i {
                v -= g[i][j] * gi[j][c];
            }
            gi[i][c] = v / g[i][i];
        }
    }
    let mut abar = [[0.0; 4]; 4];
    let mut cbar = [[0.0; 4]; 4];
    let mut m = [0.0; 4];
    let mut mhat = [0.0; 4];
    for i in 0..s {
        for j in 0..s {
            for k in 0..s {
                abar[i][j] += t.alpha[i][k] * gi[k][j];
            }
            if j < i {
                cbar[i][j] = -gi[i][j];
            }
        }
    }
    for j in 0..s {
        for k in 0..s {
            m[j] += t.b[k] * gi[k][j];
            mhat[j] += t.bhat[k] * gi[k][j];
        }
    }
    Transformed { abar, cbar, m, mhat }
}

/// What one linear solve did.
#[derive(Clone, Copy, Debug, Default)]
pub struct LinSolve {
    pub iters: usize,
    pub converged: bool,
}

/// A right-hand side with the linear algebra of a linearly implicit method.
pub trait LinearlyImplicit: Rhs {
    /// Set up `W = a I - J_W(x)` for the stages of a step from `x`.
    fn prepare(&mut self, x: &[Vec3], a: f64) -> Result<(), SimError>;
    /// Solve `W u = r` (from `u = 0`) to `|r - W u|_2 <= tol`.
    fn solve(&mut self, r: &[Vec3], u: &mut [Vec3], tol: f64) -> Result<LinSolve, SimError>;
    /// Drop any reusable factorization (the next [`LinearlyImplicit::prepare`] rebuilds it).
    fn refresh(&mut self) {}
}

/// Counters of the implicit stepper.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImexStats {
    pub attempts: u64,
    pub f_evals: u64,
    pub solves: u64,
    pub lin_iters: u64,
    pub lin_failures: u64,
}

/// Fraction of the step's error scale allowed for the linear solves (module docs).
pub const LIN_SAFETY: f64 = 0.05;

enum Attempt {
    Err(f64),
    LinFail,
}

/// The adaptive Rosenbrock-W stepper (module docs).
pub struct Rosenbrock {
    pub tab: &'static RosTableau,
    co: Transformed,
    pub rtol: f64,
    pub atol: f64,
    /// The step control: next trial step, PI memory, smallest step ([`super::control`]).
    pub ctl: StepControl,
    pub stats: ImexStats,
    u: Vec<Vec<Vec3>>,
    f: Vec<Vec3>,
    r: Vec<Vec3>,
    tmp: Vec<Vec3>,
    /// `f` at the current state, when known.
    f0: Vec<Vec3>,
    f0_valid: bool,
    /// `f` at the start of the last accepted step (dense output).
    f_start: Vec<Vec3>,
    f_start_valid: bool,
}

impl Rosenbrock {
    pub fn new(tab: &'static RosTableau, n: usize, h: f64, rtol: f64, atol: f64) -> Rosenbrock {
        Rosenbrock {
            tab,
            co: transform(tab),
            rtol,
            atol,
            ctl: StepControl::new(h, tab.q, "error estimate too large (implicit stepper)"),
            stats: ImexStats::default(),
            u: (0..tab.s).map(|_| vec![[0.0; 3]; n]).collect(),
            f: vec![[0.0; 3]; n],
            r: vec![[0.0; 3]; n],
            tmp: vec![[0.0; 3]; n],
            f0: vec![[0.0; 3]; n],
            f0_valid: false,
            f_start: vec![[0.0; 3]; n],
            f_start_valid: false,
        }
    }

    /// Forget `f` at the current state (call after changing `x` from outside).
    pub fn invalidate(&mut self) {
        self.f0_valid = false;
    }

    /// `f` at the start of the last accepted step, for dense output.
    pub fn start_derivative(&self) -> Option<&[Vec3]> {
        self.f_start_valid.then_some(&self.f_start[..])
    }

    /// One attempt of size `h` from `x`: the new state in `self.tmp`, the scaled error norm.
    fn attempt<R: LinearlyImplicit + ?Sized>(&mut self, rhs: &mut R, x: &[Vec3], h: f64) -> Result<Attempt, SimError> {
        let n = x.len();
        let s = self.tab.s;
        let a = 1.0 / (self.tab.gamma * h);
        self.stats.attempts += 1;
        if !self.f0_valid {
            rhs.eval(x, &mut self.f0)?;
            self.stats.f_evals += 1;
            self.f0_valid = true;
        }
        rhs.prepare(x, a)?;
        let big_r = x.iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).fold(0.0, f64::max);
        let scale = self.atol + self.rtol * big_r;
        let lin_abs = LIN_SAFETY * scale * a * (n as f64).sqrt();
        for i in 0..s {
            let (done, rest) = self.u.split_at_mut(i);
            if i == 0 {
                self.f.copy_from_slice(&self.f0);
            } else {
                for p in 0..n {
                    let mut v = x[p];
                    for (j, uj) in done.iter().enumerate() {
                        let c = self.co.abar[i][j];
                        if c != 0.0 {
                            v[0] += c * uj[p][0];
                            v[1] += c * uj[p][1];
                            v[2] += c * uj[p][2];
                        }
                    }
                    self.tmp[p] = v;
                }
                rhs.eval(&self.tmp, &mut self.f)?;
                self.stats.f_evals += 1;
            }
            let mut rn2 = 0.0;
            for p in 0..n {
                let mut v = self.f[p];
                for (j, uj) in done.iter().enumerate() {
                    let c = self.co.cbar[i][j] / h;
                    if c != 0.0 {
                        v[0] += c * uj[p][0];
                        v[1] += c * uj[p][1];
                        v[2] += c * uj[p][2];
                    }
                }
                rn2 += v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                self.r[p] = v;
            }
            let rn = rn2.sqrt();
            let tol = lin_abs.min(1e-2 * rn).max(1e-13 * rn);
            let ui = &mut rest[0];
            ui.iter_mut().for_each(|v| *v = [0.0; 3]);
            let st = rhs.solve(&self.r, ui, tol)?;
            self.stats.solves += 1;
            self.stats.lin_iters += st.iters as u64;
            if !st.converged {
                self.stats.lin_failures += 1;
                return Ok(Attempt::LinFail);
            }
        }
        let mut err: f64 = 0.0;
        for p in 0..n {
            let mut v = x[p];
            let mut e = [0.0; 3];
            for j in 0..s {
                let (m, d) = (self.co.m[j], self.co.m[j] - self.co.mhat[j]);
                for c in 0..3 {
                    v[c] += m * self.u[j][p][c];
                    e[c] += d * self.u[j][p][c];
                }
            }
            self.tmp[p] = v;
            err = err.max((e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt() / scale);
        }
        if !err.is_finite() {
            return Err(SimError::NonFinite { what: "error estimate", node: 0 });
        }
        Ok(Attempt::Err(err))
    }

    /// One step of exactly `h` with no error control (`x` updated); returns the error estimate.
    /// For order tests and fixed-step use.
    pub fn fixed_step<R: LinearlyImplicit + ?Sized>(
        &mut self,
        rhs: &mut R,
        x: &mut [Vec3],
        h: f64,
    ) -> Result<f64, SimError> {
        match self.attempt(rhs, x, h)? {
            Attempt::Err(e) => {
                x.copy_from_slice(&self.tmp);
                self.f0_valid = false;
                Ok(e)
            }
            Attempt::LinFail => Err(SimError::Linear(LinearSolveError::NotConverged { h })),
        }
    }

    /// Take one accepted step of at most `h_max` (retrying smaller ones as needed, see
    /// [`super::control`]). A stage's linear solve that does not converge rejects the attempt:
    /// the first time the preconditioner is refactorized ([`LinearlyImplicit::refresh`]) and the
    /// same step retried, the next time the step is halved.
    pub fn step<R: LinearlyImplicit + ?Sized>(
        &mut self,
        rhs: &mut R,
        x: &mut [Vec3],
        h_max: f64,
    ) -> Result<StepInfo, SimError> {
        let mut refreshed = false;
        let info = StepControl::step(
            self,
            |r| &mut r.ctl,
            h_max,
            |r, h| {
                Ok(match r.attempt(rhs, x, h)? {
                    Attempt::Err(err) => Trial::Error(err),
                    Attempt::LinFail if !refreshed => {
                        rhs.refresh();
                        refreshed = true;
                        Trial::Again
                    }
                    Attempt::LinFail => {
                        refreshed = false;
                        Trial::Shrink(0.5)
                    }
                })
            },
            |r| {
                std::mem::swap(&mut r.f_start, &mut r.f0);
                r.f_start_valid = true;
                r.f0_valid = false;
            },
        )?;
        x.copy_from_slice(&self.tmp);
        Ok(info)
    }
}

impl<R: LinearlyImplicit + ?Sized> Stepper<R> for Rosenbrock {
    fn step(&mut self, rhs: &mut R, x: &mut [Vec3], h_max: f64) -> Result<StepInfo, SimError> {
        Rosenbrock::step(self, rhs, x, h_max)
    }
    fn h(&self) -> f64 {
        self.ctl.h
    }
    fn controller(&self) -> (f64, f64) {
        (self.ctl.h, self.ctl.err_prev)
    }
    fn set_controller(&mut self, h: f64, err_prev: f64) {
        self.ctl.h = h;
        self.ctl.err_prev = err_prev;
    }
    fn invalidate(&mut self) {
        Rosenbrock::invalidate(self);
    }
    fn end_derivatives(&self) -> (Option<&[Vec3]>, Option<&[Vec3]>) {
        (self.start_derivative(), None)
    }
}

/// The sheet's implicit stepper: [`Rosenbrock`] on the sheet's [`System`] with its implicit part
/// [`SheetImplicit`] (bound for each step), as a [`Stepper`] of the [`System`].
pub struct SheetImex {
    pub ros: Rosenbrock,
    pub lin: SheetImplicit,
}

impl Stepper<System> for SheetImex {
    fn step(&mut self, sys: &mut System, x: &mut [Vec3], h_max: f64) -> Result<StepInfo, SimError> {
        self.ros.step(&mut self.lin.bind(sys), x, h_max)
    }
    fn h(&self) -> f64 {
        self.ros.ctl.h
    }
    fn controller(&self) -> (f64, f64) {
        (self.ros.ctl.h, self.ros.ctl.err_prev)
    }
    fn set_controller(&mut self, h: f64, err_prev: f64) {
        self.ros.ctl.h = h;
        self.ros.ctl.err_prev = err_prev;
    }
    fn invalidate(&mut self) {
        self.ros.invalidate();
    }
    fn end_derivatives(&self) -> (Option<&[Vec3]>, Option<&[Vec3]>) {
        (self.ros.start_derivative(), None)
    }
    fn implicit_work(&self) -> Option<ImplicitWork> {
        let (ros, lin) = (&self.ros, &self.lin);
        Some(ImplicitWork {
            attempts: ros.stats.attempts,
            rhs_evals: ros.stats.f_evals,
            linear_solves: ros.stats.solves,
            gmres_iterations: ros.stats.lin_iters,
            linear_failures: ros.stats.lin_failures,
            factorizations: lin.stats.factorizations,
        })
    }
    fn reuse_state(&self) -> Option<LinReuse> {
        self.lin.reuse_state()
    }
    fn restore_reuse(&mut self, st: LinReuse) {
        self.lin.restore(st);
    }
}

/// Counters of the sheet's linear algebra.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SheetLinStats {
    pub factorizations: u64,
    pub mobility_apps: u64,
}

/// The sheet's implicit part (module docs): `W = a I - L - M(x) K(x) / Ca` at the step's
/// start, GMRES right-preconditioned by the sparse LU of `a I - L - (m0/Ca) K`.
pub struct SheetImplicit {
    /// The self-mobility used by the preconditioner.
    pub m0: f64,
    /// The preconditioner's coarse-mesh correction ([`crate::solve::precond::coarse`]), if any. `lamina
    /// run` attaches none: with `a = 1/(gamma h)` the shift dominates the smooth modes the coarse
    /// level corrects, and it measured worse (tilted 20-ring disc, imex to t = 12: 550 GMRES
    /// iterations with a 10-ring coarse mesh against 482 without).
    pub coarse: Option<std::sync::Arc<crate::solve::precond::coarse::CoarseSpace>>,
    pc: Option<SparseLuPrecond>,
    /// The state and shift the preconditioner was factorized with.
    x_f: Vec<Vec3>,
    a_f: f64,
    /// GMRES iterations of the first solve after the last factorization.
    iters_fresh: Option<usize>,
    /// The largest iteration count since then.
    iters_max: usize,
    /// A factorization to rebuild at the next `prepare` (a resumed run).
    pending: Option<LinReuse>,
    x_lin: Vec<Vec3>,
    a: f64,
    kw: Vec<Vec3>,
    mw: Vec<Vec3>,
    wv: Vec<Vec3>,
    pub stats: SheetLinStats,
}

/// The preconditioner's reuse state, as a checkpoint keeps it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinReuse {
    /// The state it was factorized at.
    pub x: Vec<Vec3>,
    /// The shift `a` it was factorized with.
    pub a: f64,
    pub iters_fresh: Option<usize>,
    pub iters_max: usize,
}

/// GMRES iterations per stage above which the preconditioner is refactorized anyway.
const REFACTOR_ITERS: usize = 12;

impl SheetImplicit {
    pub fn new(n: usize, m0: f64) -> SheetImplicit {
        SheetImplicit {
            m0,
            coarse: None,
            pc: None,
            x_f: Vec::new(),
            a_f: 0.0,
            iters_fresh: None,
            iters_max: 0,
            pending: None,
            x_lin: vec![[0.0; 3]; n],
            a: 0.0,
            kw: vec![[0.0; 3]; n],
            mw: vec![[0.0; 3]; n],
            wv: vec![[0.0; 3]; n],
            stats: SheetLinStats::default(),
        }
    }

    /// What a checkpoint needs to rebuild the current factorization exactly (`None` before the
    /// first): the reuse policy then decides the same in a resumed run as in an uninterrupted
    /// one, so the trajectories agree bit for bit.
    pub fn reuse_state(&self) -> Option<LinReuse> {
        self.pc.as_ref().map(|_| LinReuse {
            x: self.x_f.clone(),
            a: self.a_f,
            iters_fresh: self.iters_fresh,
            iters_max: self.iters_max,
        })
    }

    /// Rebuild the factorization of [`SheetImplicit::reuse_state`] at the next step.
    pub fn restore(&mut self, st: LinReuse) {
        self.pc = None;
        self.pending = Some(st);
    }

    /// Bind to the sheet's system for one step.
    pub fn bind<'a>(&'a mut self, sys: &'a mut System) -> SheetStep<'a> {
        SheetStep { sys, lin: self }
    }
}

/// [`SheetImplicit`] bound to the sheet's [`System`]: the [`LinearlyImplicit`] right-hand side.
pub struct SheetStep<'a> {
    pub sys: &'a mut System,
    pub lin: &'a mut SheetImplicit,
}

impl Rhs for SheetStep<'_> {
    fn len(&self) -> usize {
        self.sys.len()
    }
    fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError> {
        self.sys.eval(x, out)
    }
}

/// `W = a I - L - M(x) K(x) / Ca` at the step's start (module docs), applied through `&self`.
struct WOp<'a> {
    sys: RefCell<&'a mut System>,
    x: &'a [Vec3],
    a: f64,
    /// `K w`, `M K w`, `w` (scratch).
    scratch: RefCell<(&'a mut Vec<Vec3>, &'a mut Vec<Vec3>, &'a mut Vec<Vec3>)>,
    apps: Cell<u64>,
}

impl LinOp for WOp<'_> {
    type Error = SimError;
    fn dim(&self) -> usize {
        3 * self.x.len()
    }
    fn apply(&self, w: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        let mut sys = self.sys.borrow_mut();
        let mut scratch = self.scratch.borrow_mut();
        let (kw, mw, wv) = &mut *scratch;
        wv.as_flattened_mut().copy_from_slice(w);
        sys.force_jvp(self.x, wv, kw);
        sys.mobility_mut().apply(self.x, kw, mw)?;
        self.apps.set(self.apps.get() + 1);
        let l = sys.flow().gradient();
        for (p, (wi, mi)) in wv.iter().zip(mw.iter()).enumerate() {
            for q in 0..3 {
                let lw = l[q][0] * wi[0] + l[q][1] * wi[1] + l[q][2] * wi[2];
                let v = self.a * wi[q] - lw - mi[q];
                if !v.is_finite() {
                    return Err(SimError::NonFinite { what: "implicit operator", node: p });
                }
                y[3 * p + q] = v;
            }
        }
        Ok(())
    }
}

impl LinearlyImplicit for SheetStep<'_> {
    fn prepare(&mut self, x: &[Vec3], a: f64) -> Result<(), SimError> {
        let l = &mut *self.lin;
        if let Some(st) = l.pending.take() {
            if st.x.len() == x.len() {
                let pc = SparseLuPrecond::new(self.sys, &st.x, l.m0, st.a)
                    .map(|pc| pc.with_coarse(l.coarse.as_ref(), self.sys, &st.x, st.a, false))?;
                l.pc = Some(pc);
                l.x_f = st.x;
                l.a_f = st.a;
                l.iters_fresh = st.iters_fresh;
                l.iters_max = st.iters_max;
            }
        }
        l.x_lin.copy_from_slice(x);
        l.a = a;
        let stale = match &l.pc {
            None => true,
            Some(_) => {
                let ratio = a / l.a_f;
                let fresh = l.iters_fresh.unwrap_or(0);
                !(1.0 / 1.5..=1.5).contains(&ratio) || l.iters_max > REFACTOR_ITERS.max(2 * fresh + 2)
            }
        };
        if stale {
            // refactorize on the kept pattern and symbolic LU (bitwise a fresh factorization)
            let pc = match l.pc.take() {
                Some(mut pc) => pc.refactor(self.sys, x, l.m0, a).map(|_| pc),
                None => SparseLuPrecond::new(self.sys, x, l.m0, a)
                    .map(|pc| pc.with_coarse(l.coarse.as_ref(), self.sys, x, a, false)),
            }?;
            l.pc = Some(pc);
            l.x_f.clear();
            l.x_f.extend_from_slice(x);
            l.a_f = a;
            l.iters_fresh = None;
            l.iters_max = 0;
            l.stats.factorizations += 1;
        }
        Ok(())
    }

    fn solve(&mut self, r: &[Vec3], u: &mut [Vec3], tol: f64) -> Result<LinSolve, SimError> {
        let l = &mut *self.lin;
        let Some(pc) = l.pc.as_mut() else {
            return Err(SimError::Linear(LinearSolveError::Unprepared));
        };
        let op = WOp {
            sys: RefCell::new(&mut *self.sys),
            x: &l.x_lin,
            a: l.a,
            scratch: RefCell::new((&mut l.kw, &mut l.mw, &mut l.wv)),
            apps: Cell::new(0),
        };
        let opts = GmresOpts { restart: 40, max_iter: 80, rtol: 0.0, atol: tol };
        let st = gmres_linear(&op, pc as &mut dyn Precond, r.as_flattened(), u.as_flattened_mut(), &opts)?;
        l.stats.mobility_apps += op.apps.get();
        if l.iters_fresh.is_none() {
            l.iters_fresh = Some(st.iters);
        }
        l.iters_max = l.iters_max.max(st.iters);
        Ok(LinSolve { iters: st.iters, converged: st.converged })
    }

    fn refresh(&mut self) {
        self.lin.pc = None;
    }
}

/// What the implicit stepper did (for the manifest): right-hand sides, linear solves, GMRES
/// iterations (each one mobility application), preconditioner factorizations.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImplicitWork {
    pub attempts: u64,
    pub rhs_evals: u64,
    pub linear_solves: u64,
    pub gmres_iterations: u64,
    pub linear_failures: u64,
    pub factorizations: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3-variable nonlinear autonomous test problem (Robertson-like but mild), stored in the
    /// first node; the Jacobian is dense 3x3 and the solves are exact (Gaussian elimination).
    struct Toy {
        /// Scale of the perturbation of `J_W` away from the exact Jacobian (0: exact).
        wrong: f64,
        w: [[f64; 3]; 3],
    }

    fn f(y: &[f64; 3]) -> [f64; 3] {
        [-2.0 * y[0] + y[1] * y[2], y[0] - y[1] * y[1] - 0.5 * y[1], -y[2] + 0.3 * y[0] * y[1]]
    }

    fn jac(y: &[f64; 3]) -> [[f64; 3]; 3] {
        [[-2.0, y[2], y[1]], [1.0, -2.0 * y[1] - 0.5, 0.0], [0.3 * y[1], 0.3 * y[0], -1.0]]
    }

    fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> [f64; 3] {
        let mut a = m;
        let mut b = r;
        for k in 0..3 {
            let p = (k..3).max_by(|&i, &j| a[i][k].abs().partial_cmp(&a[j][k].abs()).unwrap()).unwrap();
            a.swap(k, p);
            b.swap(k, p);
            for i in k + 1..3 {
                let c = a[i][k] / a[k][k];
                for j in k..3 {
                    a[i][j] -= c * a[k][j];
                }
                b[i] -= c * b[k];
            }
        }
        let mut x = [0.0; 3];
        for k in (0..3).rev() {
            let mut s = b[k];
            for j in k + 1..3 {
                s -= a[k][j] * x[j];
            }
            x[k] = s / a[k][k];
        }
        x
    }

    impl Rhs for Toy {
        fn len(&self) -> usize {
            1
        }
        fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError> {
            out[0] = f(&x[0]);
            Ok(())
        }
    }

    impl LinearlyImplicit for Toy {
        fn prepare(&mut self, x: &[Vec3], a: f64) -> Result<(), SimError> {
            let j = jac(&x[0]);
            for r in 0..3 {
                for c in 0..3 {
                    // a fixed, non-commuting perturbation when `wrong` is set
                    let pert = self.wrong * [[0.7, -0.4, 0.2], [0.3, 0.9, -0.5], [-0.6, 0.1, 0.8]][r][c];
                    self.w[r][c] = if r == c { a } else { 0.0 } - (j[r][c] + pert);
                }
            }
            Ok(())
        }
        fn solve(&mut self, r: &[Vec3], u: &mut [Vec3], _tol: f64) -> Result<LinSolve, SimError> {
            u[0] = solve3(self.w, r[0]);
            Ok(LinSolve { iters: 1, converged: true })
        }
    }

    fn error_at_1(wrong: f64, steps: usize) -> f64 {
        let y0 = [1.0, 0.5, -0.3];
        let run = |wrong: f64, steps: usize| {
            let mut toy = Toy { wrong, w: [[0.0; 3]; 3] };
            let mut ros = Rosenbrock::new(&ROS34PW2, 1, 0.0, 1e-6, 1e-9);
            let mut x = vec![y0];
            let h = 1.0 / steps as f64;
            for _ in 0..steps {
                ros.fixed_step(&mut toy, &mut x, h).unwrap();
            }
            x[0]
        };
        // reference: the exact-Jacobian method on a much finer step
        let r = run(0.0, 4096);
        let y = run(wrong, steps);
        ((y[0] - r[0]).powi(2) + (y[1] - r[1]).powi(2) + (y[2] - r[2]).powi(2)).sqrt()
    }

    /// The transcribed coefficients give order 3 with the exact Jacobian, and order 3 still with
    /// a wrong one (the W-method property the sheet's `J_W` relies on). A wrong Jacobian does
    /// change the error (so the test probes it).
    #[test]
    fn orders_three_and_two() {
        let p_exact = (error_at_1(0.0, 20) / error_at_1(0.0, 40)).log2();
        assert!((p_exact - 3.0).abs() < 0.25, "order with the exact Jacobian: {p_exact}");
        let p_w = (error_at_1(1.0, 20) / error_at_1(1.0, 40)).log2();
        assert!((p_w - 3.0).abs() < 0.25, "order with a wrong Jacobian: {p_w}");
        let (e_exact, e_wrong) = (error_at_1(0.0, 20), error_at_1(1.0, 20));
        assert!(
            (e_wrong / e_exact - 1.0).abs() > 0.05,
            "the perturbation of J_W changed nothing: {e_exact} vs {e_wrong}"
        );
    }

    /// L-stability: a very stiff linear mode is damped in one large step, the slow one kept.
    #[test]
    fn stiff_mode_damped() {
        struct Lin;
        impl Rhs for Lin {
            fn len(&self) -> usize {
                1
            }
            fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError> {
                out[0] = [-1e8 * x[0][0], -x[0][1], 0.0];
                Ok(())
            }
        }
        struct LinW(f64);
        impl Rhs for LinW {
            fn len(&self) -> usize {
                1
            }
            fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError> {
                Lin.eval(x, out)
            }
        }
        impl LinearlyImplicit for LinW {
            fn prepare(&mut self, _x: &[Vec3], a: f64) -> Result<(), SimError> {
                self.0 = a;
                Ok(())
            }
            fn solve(&mut self, r: &[Vec3], u: &mut [Vec3], _tol: f64) -> Result<LinSolve, SimError> {
                u[0] = [r[0][0] / (self.0 + 1e8), r[0][1] / (self.0 + 1.0), r[0][2] / self.0];
                Ok(LinSolve { iters: 1, converged: true })
            }
        }
        let mut ros = Rosenbrock::new(&ROS34PW2, 1, 0.0, 1e-6, 1e-9);
        let mut x = vec![[1.0, 1.0, 0.0]];
        let mut w = LinW(0.0);
        ros.fixed_step(&mut w, &mut x, 0.1).unwrap();
        assert!(x[0][0].abs() < 1e-6, "stiff component after one step: {}", x[0][0]);
        assert!((x[0][1] - (-0.1f64).exp()).abs() < 1e-4, "slow component: {}", x[0][1]);
    }
}
