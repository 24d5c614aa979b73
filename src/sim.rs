//! The right-hand side of the sheet's equation of motion and its time integration.
//!
//! ## Equation of motion (paper Sec. 2.3, `shared/notes/physics.md`)
//! `dX_i/dt = v_inf(X_i) + sum_j G(X_i - X_j) F_j` (self term `j = i` included), with the nodal
//! force on the fluid `F = (F_membrane + F_bending) / Ca` (forces are computed with `G = 1`; in
//! units of `eta epsdot a^2`). [`System::velocity`] evaluates it matrix-free; it is the one place
//! the right-hand side lives, so future Newton-Krylov / continuation / implicit code calls it too.
//! The flows are steady, so the system is autonomous.
//!
//! ## Steppers
//! Generic over [`Rhs`] and allocation-free per step (buffers are owned and reused):
//! * [`Rk4`]: classical fixed-step RK4 (the paper's), step `dt = min(0.1 Ca l_min, 5e-4)` by default.
//! * [`Erk`]: embedded explicit Runge-Kutta pairs with a PI step-size controller (Hairer-Wanner
//!   II, IV.2): Bogacki-Shampine 3(2) and Dormand-Prince 5(4), both FSAL. The error of a step is
//!   `max_i |x_i - x̂_i| / (atol + rtol R)` with `R = max_i |x_i|` (positions are judged against
//!   the sheet's size); a step is accepted when it is `<= 1`. A stage that meets an inverted or
//!   degenerate triangle or a non-finite value rejects the step and retries with a quarter of it.

// Index loops over the 3 coordinates read more clearly than iterator chains here.
#![allow(clippy::needless_range_loop)]

use crate::bending::Bending;
use crate::flow::Flow;
use crate::material::{ElementError, Law, Membrane};
use crate::mesh::{Mesh, MeshError};
use crate::mobility::{Mobility, MobilityError};
use crate::Vec3;

/// Why a right-hand side evaluation or a step failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{0} (an inverted or degenerate triangle: the step was probably unstable; reduce time.dt or try time.method = \"bs32\")")]
    Element(#[from] ElementError),
    #[error("non-finite {what} at node {node}")]
    NonFinite { what: &'static str, node: usize },
    #[error(transparent)]
    Mobility(#[from] MobilityError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("unstable step: in one step of {h:.3e} a node's displacement departed from h * (its velocity) by {dist:.3e}, more than a quarter of the shortest rest edge ({l_min:.3e}); reduce time.dt or use an adaptive method (time.method = \"bs32\"); if that step collapses too (bending makes the stable explicit step shrink like l_min^3 once the sheet leaves its plane), use the stiffly stable time.method = \"imex\"")]
    Unstable { dist: f64, h: f64, l_min: f64 },
    #[error("step size fell to {h:.3e} (below {h_min:.1e}): the adaptive stepper cannot make progress; last problem: {last}. If the explicit step collapses on a fine mesh (stiff bending or membrane modes), use the stiffly stable time.method = \"imex\"")]
    StepUnderflow { h: f64, h_min: f64, last: String },
}

impl SimError {
    /// Whether an adaptive stepper may retry with a smaller step.
    pub fn is_recoverable(&self) -> bool {
        matches!(
            self,
            SimError::Element(_) | SimError::NonFinite { .. } | SimError::Mobility(MobilityError::NonFinite { .. })
        )
    }
}

/// What one right-hand-side evaluation measured besides the velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Diagnostics {
    /// Membrane (in-plane) elastic energy, units `G a^2`.
    pub elastic_energy: f64,
    /// Bending energy, units `G a^2`.
    pub bending_energy: f64,
}

/// An autonomous right-hand side `dx/dt = f(x)` on node positions.
pub trait Rhs {
    /// Number of nodes.
    fn len(&self) -> usize;
    /// No nodes.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `out = f(x)`.
    fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError>;
}

/// The sheet in its flow: the right-hand side of the equation of motion.
pub struct System {
    pub membrane: Membrane,
    pub bending: Bending,
    pub flow: Flow,
    pub mobility: Box<dyn Mobility>,
    pub ca: f64,
    /// The bending constant `k_b` (bending is skipped when it is 0).
    pub k_b: f64,
    force: Vec<Vec3>,
    n: usize,
}

impl System {
    /// Build from the rest mesh, the law, the bending constant `k_b` (not `K_B`), the flow, the
    /// mobility and `Ca`.
    pub fn new(
        mesh: &Mesh,
        law: Law,
        k_b: f64,
        flow: Flow,
        mobility: Box<dyn Mobility>,
        ca: f64,
    ) -> Result<System, SimError> {
        let membrane = Membrane::new(mesh, law)?;
        let bending = Bending::new(mesh, k_b);
        let n = mesh.nodes.len();
        Ok(System { membrane, bending, flow, mobility, ca, k_b, force: vec![[0.0; 3]; n], n })
    }

    /// Compute the nodal forces on the fluid `F = (F_membrane + F_bending) / Ca` at `x` into the
    /// internal buffer (see [`System::force`]); returns the energies.
    pub fn compute_forces(&mut self, x: &[Vec3]) -> Result<Diagnostics, SimError> {
        if x.len() != self.n {
            return Err(SimError::Mesh(MeshError::Invalid(format!(
                "{} positions for a mesh of {} nodes",
                x.len(),
                self.n
            ))));
        }
        for f in self.force.iter_mut() {
            *f = [0.0; 3];
        }
        let elastic_energy = self.membrane.add_forces(x, &mut self.force)?;
        let bending_energy = if self.k_b != 0.0 { self.bending.add_forces(x, &mut self.force) } else { 0.0 };
        let s = 1.0 / self.ca;
        for (i, f) in self.force.iter_mut().enumerate() {
            f[0] *= s;
            f[1] *= s;
            f[2] *= s;
            if !(f[0].is_finite() && f[1].is_finite() && f[2].is_finite()) {
                return Err(SimError::NonFinite { what: "force", node: i });
            }
        }
        Ok(Diagnostics { elastic_energy, bending_energy })
    }

    /// `out = v_inf(x) + M(x) F(x)`: node velocities; also leaves `F` in [`System::force`].
    pub fn velocity(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<Diagnostics, SimError> {
        if let Some(i) = x.iter().position(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite())) {
            return Err(SimError::NonFinite { what: "position", node: i });
        }
        let d = self.compute_forces(x)?;
        self.mobility.apply(x, &self.force, out)?;
        self.flow.add_velocity(x, out);
        if let Some(i) = out.iter().position(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite())) {
            return Err(SimError::NonFinite { what: "velocity", node: i });
        }
        Ok(d)
    }

    /// The forces on the fluid from the last evaluation.
    pub fn force(&self) -> &[Vec3] {
        &self.force
    }
}

impl Rhs for System {
    fn len(&self) -> usize {
        self.n
    }
    fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError> {
        self.velocity(x, out).map(|_| ())
    }
}

#[inline]
fn axpy_into(out: &mut [Vec3], x: &[Vec3], terms: &[(f64, &[Vec3])]) {
    for i in 0..out.len() {
        let mut v = x[i];
        for (c, k) in terms {
            if *c != 0.0 {
                v[0] += c * k[i][0];
                v[1] += c * k[i][1];
                v[2] += c * k[i][2];
            }
        }
        out[i] = v;
    }
}

/// Classical fourth-order Runge-Kutta with a fixed step.
pub struct Rk4 {
    k: [Vec<Vec3>; 4],
    tmp: Vec<Vec3>,
}

impl Rk4 {
    pub fn new(n: usize) -> Rk4 {
        Rk4 { k: std::array::from_fn(|_| vec![[0.0; 3]; n]), tmp: vec![[0.0; 3]; n] }
    }

    /// The velocity at the start of the last step.
    pub fn k1(&self) -> &[Vec3] {
        &self.k[0]
    }

    /// Advance `x` by `h` in place (unchanged on error).
    pub fn step<R: Rhs + ?Sized>(&mut self, rhs: &mut R, x: &mut [Vec3], h: f64) -> Result<(), SimError> {
        let [k1, k2, k3, k4] = &mut self.k;
        rhs.eval(x, k1)?;
        axpy_into(&mut self.tmp, x, &[(0.5 * h, k1)]);
        rhs.eval(&self.tmp, k2)?;
        axpy_into(&mut self.tmp, x, &[(0.5 * h, k2)]);
        rhs.eval(&self.tmp, k3)?;
        axpy_into(&mut self.tmp, x, &[(h, k3)]);
        rhs.eval(&self.tmp, k4)?;
        let h6 = h / 6.0;
        for i in 0..x.len() {
            for c in 0..3 {
                x[i][c] += h6 * (k1[i][c] + 2.0 * k2[i][c] + 2.0 * k3[i][c] + k4[i][c]);
            }
        }
        Ok(())
    }
}

/// The Butcher tableau of an embedded explicit pair (FSAL: the last stage is at the new point).
pub struct Tableau {
    pub name: &'static str,
    pub c: &'static [f64],
    /// Lower-triangular `a` rows (row `s` has `s` entries).
    pub a: &'static [&'static [f64]],
    /// Weights of the propagated solution.
    pub b: &'static [f64],
    /// Weights of the embedded (error) solution.
    pub bhat: &'static [f64],
    /// `min(p, p̂) + 1`, the exponent denominator of the controller.
    pub q: f64,
    /// First same as last: `b` equals the last row of `a` and `c_last = 1`.
    pub fsal: bool,
}

/// Bogacki-Shampine 3(2), FSAL, 4 stages (3 new evaluations per accepted step).
pub const BS32: Tableau = Tableau {
    name: "bs32",
    c: &[0.0, 0.5, 0.75, 1.0],
    a: &[&[], &[0.5], &[0.0, 0.75], &[2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0]],
    b: &[2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0, 0.0],
    bhat: &[7.0 / 24.0, 0.25, 1.0 / 3.0, 0.125],
    q: 3.0,
    fsal: true,
};

/// Dormand-Prince 5(4), FSAL, 7 stages (6 new evaluations per accepted step).
pub const DP54: Tableau = Tableau {
    name: "dp54",
    c: &[0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0],
    a: &[
        &[],
        &[0.2],
        &[3.0 / 40.0, 9.0 / 40.0],
        &[44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0],
        &[19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0],
        &[9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
        &[35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
    ],
    b: &[35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0],
    bhat: &[5179.0 / 57600.0, 0.0, 7571.0 / 16695.0, 393.0 / 640.0, -92097.0 / 339200.0, 187.0 / 2100.0, 1.0 / 40.0],
    q: 5.0,
    fsal: true,
};

/// Outcome of one accepted adaptive step.
#[derive(Clone, Copy, Debug)]
pub struct StepInfo {
    /// The step actually taken.
    pub h: f64,
    /// Rejected attempts before it.
    pub rejected: u32,
}

/// An embedded explicit Runge-Kutta stepper with a PI controller.
pub struct Erk {
    pub tab: &'static Tableau,
    pub rtol: f64,
    pub atol: f64,
    /// The next trial step.
    pub h: f64,
    /// The previous accepted error (PI controller memory), at least 1e-4.
    pub err_prev: f64,
    /// Smallest step before giving up.
    pub h_min: f64,
    k: Vec<Vec<Vec3>>,
    tmp: Vec<Vec3>,
    fsal_valid: bool,
}

const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 5.0;

impl Erk {
    pub fn new(tab: &'static Tableau, n: usize, h: f64, rtol: f64, atol: f64) -> Erk {
        Erk {
            tab,
            rtol,
            atol,
            h,
            err_prev: 1e-4,
            h_min: 1e-12,
            k: (0..tab.c.len()).map(|_| vec![[0.0; 3]; n]).collect(),
            tmp: vec![[0.0; 3]; n],
            fsal_valid: false,
        }
    }

    /// Forget the stored first stage (call after changing `x` from outside).
    pub fn invalidate(&mut self) {
        self.fsal_valid = false;
    }

    /// After an accepted step of an FSAL pair: `(f(x_old), f(x_new))`, the derivatives at both
    /// ends of the step (for dense output by cubic Hermite interpolation).
    pub fn end_derivatives(&self) -> Option<(&[Vec3], &[Vec3])> {
        if self.tab.fsal && self.fsal_valid {
            Some((&self.k[self.k.len() - 1], &self.k[0]))
        } else {
            None
        }
    }

    /// Make sure the first stage `f(x)` is stored (evaluate it if not).
    pub fn prime<R: Rhs + ?Sized>(&mut self, rhs: &mut R, x: &[Vec3]) -> Result<(), SimError> {
        if !self.fsal_valid {
            rhs.eval(x, &mut self.k[0])?;
            self.fsal_valid = true;
        }
        Ok(())
    }

    /// The state was translated by `-c` in a linear flow whose velocity at `c` is `dv`: the
    /// stored first stage becomes `f(x) - dv` (exact in exact arithmetic; forces and the
    /// mobility are translation invariant) instead of being evaluated again.
    pub fn shift_first_stage(&mut self, dv: Vec3) {
        if self.fsal_valid {
            for k in self.k[0].iter_mut() {
                k[0] -= dv[0];
                k[1] -= dv[1];
                k[2] -= dv[2];
            }
        }
    }

    /// One attempt of size `h` from `x`: leaves the propagated solution in `self.tmp`, returns
    /// the scaled error norm.
    fn attempt<R: Rhs + ?Sized>(&mut self, rhs: &mut R, x: &[Vec3], h: f64) -> Result<f64, SimError> {
        let s = self.tab.c.len();
        if !(self.tab.fsal && self.fsal_valid) {
            rhs.eval(x, &mut self.k[0])?;
            self.fsal_valid = true;
        }
        for st in 1..s {
            let row = self.tab.a[st];
            let (done, rest) = self.k.split_at_mut(st);
            for i in 0..x.len() {
                let mut v = x[i];
                for (j, a) in row.iter().enumerate() {
                    if *a != 0.0 {
                        let kj = &done[j][i];
                        v[0] += h * a * kj[0];
                        v[1] += h * a * kj[1];
                        v[2] += h * a * kj[2];
                    }
                }
                self.tmp[i] = v;
            }
            rhs.eval(&self.tmp, &mut rest[0])?;
        }
        // propagated solution (for FSAL it is the last stage's argument, already in tmp)
        if !self.tab.fsal {
            for i in 0..x.len() {
                let mut v = x[i];
                for (j, b) in self.tab.b.iter().enumerate() {
                    v[0] += h * b * self.k[j][i][0];
                    v[1] += h * b * self.k[j][i][1];
                    v[2] += h * b * self.k[j][i][2];
                }
                self.tmp[i] = v;
            }
        }
        let r = x.iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).fold(0.0, f64::max);
        let scale = self.atol + self.rtol * r;
        let mut err: f64 = 0.0;
        for i in 0..x.len() {
            let mut e = [0.0; 3];
            for j in 0..s {
                let d = self.tab.b[j] - self.tab.bhat[j];
                if d != 0.0 {
                    e[0] += h * d * self.k[j][i][0];
                    e[1] += h * d * self.k[j][i][1];
                    e[2] += h * d * self.k[j][i][2];
                }
            }
            let en = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt() / scale;
            err = err.max(en);
        }
        if !err.is_finite() {
            return Err(SimError::NonFinite { what: "error estimate", node: 0 });
        }
        Ok(err)
    }

    /// Take one accepted step of at most `h_max` (retrying smaller ones as needed); `x` is updated.
    pub fn step<R: Rhs + ?Sized>(&mut self, rhs: &mut R, x: &mut [Vec3], h_max: f64) -> Result<StepInfo, SimError> {
        let mut rejected = 0u32;
        loop {
            let clipped = self.h >= h_max;
            let h = self.h.min(h_max);
            if h < self.h_min {
                return Err(SimError::StepUnderflow { h, h_min: self.h_min, last: "error estimate too large".into() });
            }
            match self.attempt(rhs, x, h) {
                Ok(err) if err <= 1.0 => {
                    let e = err.max(1e-10);
                    let fac = (SAFETY * e.powf(-0.7 / self.tab.q) * self.err_prev.powf(0.4 / self.tab.q))
                        .clamp(FAC_MIN, FAC_MAX);
                    let proposal = h * fac;
                    self.h = if clipped { self.h.max(proposal) } else { proposal };
                    self.err_prev = e.max(1e-4);
                    x.copy_from_slice(&self.tmp);
                    if self.tab.fsal {
                        let last = self.k.len() - 1;
                        self.k.swap(0, last);
                        self.fsal_valid = true;
                    } else {
                        self.fsal_valid = false;
                    }
                    return Ok(StepInfo { h, rejected });
                }
                Ok(err) => {
                    rejected += 1;
                    let fac = (SAFETY * err.powf(-1.0 / self.tab.q)).clamp(FAC_MIN, 1.0);
                    self.h = h * fac;
                }
                Err(e) if e.is_recoverable() => {
                    rejected += 1;
                    // x is unchanged, so k[0] (already evaluated at x) stays valid
                    self.h = h * 0.25;
                    if self.h < self.h_min {
                        return Err(SimError::StepUnderflow { h: self.h, h_min: self.h_min, last: e.to_string() });
                    }
                }
                Err(e) => return Err(e),
            }
        }
    }
}

/// The time stepper a scene asks for.
pub enum Stepper {
    Rk4 { rk: Rk4, dt: f64 },
    Erk(Erk),
}

impl Stepper {
    /// Step size used last or proposed next (for output).
    pub fn h(&self) -> f64 {
        match self {
            Stepper::Rk4 { dt, .. } => *dt,
            Stepper::Erk(e) => e.h,
        }
    }
}

/// A sheet's state and its integration: positions, time, step counters.
pub struct Simulation {
    pub sys: System,
    pub stepper: Stepper,
    pub x: Vec<Vec3>,
    pub t: f64,
    pub steps: u64,
    pub rejected: u64,
    /// Shortest rest edge, for the instability check of fixed steps.
    pub l_min: f64,
    prev: Vec<Vec3>,
}

impl Simulation {
    pub fn new(sys: System, stepper: Stepper, x: Vec<Vec3>, t: f64, l_min: f64) -> Simulation {
        let prev = x.clone();
        Simulation { sys, stepper, x, t, steps: 0, rejected: 0, l_min, prev }
    }

    /// Translate the sheet so that its node centroid is at the origin (see `flow.recenter`);
    /// returns the shift applied. The adaptive stepper's stored first stage is dropped.
    pub fn recenter(&mut self) -> Vec3 {
        let n = self.x.len().max(1) as f64;
        let mut c = [0.0; 3];
        for p in &self.x {
            for k in 0..3 {
                c[k] += p[k];
            }
        }
        for ck in c.iter_mut() {
            *ck /= n;
        }
        if c != [0.0; 3] {
            for p in self.x.iter_mut() {
                for k in 0..3 {
                    p[k] -= c[k];
                }
            }
            if let Stepper::Erk(e) = &mut self.stepper {
                e.invalidate();
            }
        }
        c
    }

    /// Take one step of the stepper's own size, never shortened for output times (so the
    /// trajectory does not depend on them; outputs between steps come from
    /// [`hermite`] interpolation). Returns the step taken. On error the state is unchanged.
    /// `rk4`'s step is checked for instability as in [`Simulation::advance_to`].
    pub fn step_once(&mut self) -> Result<f64, SimError> {
        let h = match &mut self.stepper {
            Stepper::Rk4 { rk, dt } => {
                let h = *dt;
                self.prev.copy_from_slice(&self.x);
                rk.step(&mut self.sys, &mut self.x, h)?;
                if let Err(e) = check_fixed_step(&self.x, &self.prev, rk.k1(), h, self.l_min) {
                    self.x.copy_from_slice(&self.prev);
                    return Err(e);
                }
                self.t += h;
                h
            }
            Stepper::Erk(e) => {
                let info = e.step(&mut self.sys, &mut self.x, f64::INFINITY)?;
                self.rejected += info.rejected as u64;
                self.t += info.h;
                info.h
            }
        };
        self.steps += 1;
        Ok(h)
    }

    /// Translate the sheet so that its node centroid is at the origin, keeping an adaptive
    /// stepper's stored first stage valid (evaluated first if needed, then shifted by the
    /// imposed flow's velocity at the centroid: the flows are linear and the rest is
    /// translation invariant). Deterministic: a run resumed from a checkpoint written just
    /// before this call repeats it bit for bit. Returns the shift.
    pub fn recenter_keeping_stages(&mut self) -> Result<Vec3, SimError> {
        if let Stepper::Erk(e) = &mut self.stepper {
            e.prime(&mut self.sys, &self.x)?;
        }
        let n = self.x.len().max(1) as f64;
        let mut c = [0.0; 3];
        for p in &self.x {
            for k in 0..3 {
                c[k] += p[k];
            }
        }
        for ck in c.iter_mut() {
            *ck /= n;
        }
        if c != [0.0; 3] {
            for p in self.x.iter_mut() {
                for k in 0..3 {
                    p[k] -= c[k];
                }
            }
            if let Stepper::Erk(e) = &mut self.stepper {
                let mut dv = [[0.0; 3]];
                self.sys.flow.add_velocity(&[c], &mut dv);
                e.shift_first_stage(dv[0]);
            }
        }
        Ok(c)
    }

    /// Step until `t == t_target` exactly (the last step is shortened to land on it; a fixed
    /// step within a relative `1e-6` of the remainder is stretched to it instead of leaving a
    /// sliver). On error the state is that of the last completed step.
    pub fn advance_to(&mut self, t_target: f64) -> Result<(), SimError> {
        while self.t < t_target {
            let remaining = t_target - self.t;
            match &mut self.stepper {
                Stepper::Rk4 { rk, dt } => {
                    let h = if remaining <= *dt * (1.0 + 1e-6) { remaining } else { *dt };
                    self.prev.copy_from_slice(&self.x);
                    rk.step(&mut self.sys, &mut self.x, h)?;
                    if let Err(e) = check_fixed_step(&self.x, &self.prev, rk.k1(), h, self.l_min) {
                        self.x.copy_from_slice(&self.prev);
                        return Err(e);
                    }
                    self.t = if h == remaining { t_target } else { self.t + h };
                }
                Stepper::Erk(e) => {
                    let info = e.step(&mut self.sys, &mut self.x, remaining)?;
                    self.rejected += info.rejected as u64;
                    self.t = if info.h >= remaining { t_target } else { self.t + info.h };
                }
            }
            self.steps += 1;
        }
        Ok(())
    }
}

/// Instability check of a fixed step from `prev` (velocity `v` there) to `x`: a smooth solution
/// departs from its first-order prediction `x + h v(x)` by O(h^2); an unstable mode by O(the
/// whole displacement). Fast but smooth motion (a long stretched sheet, a drifting one) does
/// not trigger it. Fails when the departure exceeds a quarter of the shortest rest edge.
fn check_fixed_step(x: &[Vec3], prev: &[Vec3], v: &[Vec3], h: f64, l_min: f64) -> Result<(), SimError> {
    let mut dmax: f64 = 0.0;
    for ((a, b), v) in x.iter().zip(prev).zip(v) {
        let d =
            ((a[0] - b[0] - h * v[0]).powi(2) + (a[1] - b[1] - h * v[1]).powi(2) + (a[2] - b[2] - h * v[2]).powi(2))
                .sqrt();
        dmax = dmax.max(d);
    }
    if dmax > 0.25 * l_min {
        return Err(SimError::Unstable { dist: dmax, h, l_min });
    }
    Ok(())
}

/// Dense output: the cubic Hermite interpolant at `theta = (t - t0) / h` in `[0, 1]` of a step
/// of size `h` from `x0` (derivative `f0`) to `x1` (derivative `f1`), into `out`. Third-order
/// accurate (local error O(h^4)), the order of `bs32` itself; for `rk4`/`dp54` the output
/// between steps is one order less accurate than the steps. `theta = 0` and `1` give `x0`
/// and `x1` exactly.
pub fn hermite(x0: &[Vec3], f0: &[Vec3], x1: &[Vec3], f1: &[Vec3], h: f64, theta: f64, out: &mut [Vec3]) {
    let t = theta;
    let h00 = (1.0 + 2.0 * t) * (1.0 - t) * (1.0 - t);
    let h10 = t * (1.0 - t) * (1.0 - t) * h;
    let h01 = t * t * (3.0 - 2.0 * t);
    let h11 = t * t * (t - 1.0) * h;
    for i in 0..out.len() {
        for c in 0..3 {
            out[i][c] = h00 * x0[i][c] + h10 * f0[i][c] + h01 * x1[i][c] + h11 * f1[i][c];
        }
    }
}
