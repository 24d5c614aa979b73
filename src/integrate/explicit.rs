//! Explicit steppers: fixed-step RK4 and embedded Runge-Kutta pairs with a PI controller.
//!
//! * [`Rk4`]: classical fixed-step RK4 (the paper's), step `dt = min(0.1 Ca l_min, 5e-4)` by default.
//! * [`Erk`]: embedded explicit Runge-Kutta pairs with a PI step-size controller (Hairer-Wanner
//!   II, IV.2): Bogacki-Shampine 3(2) and Dormand-Prince 5(4), both FSAL. The error of a step is
//!   `max_i |x_i - x̂_i| / (atol + rtol R)` with `R = max_i |x_i|` (positions are judged against
//!   the sheet's size); a step is accepted when it is `<= 1`. A stage that meets an inverted or
//!   degenerate triangle or a non-finite value rejects the step and retries with a quarter of it.
//!
//! Both are generic over [`Rhs`] and allocation-free per step (buffers are owned and reused).
//! Their stable step shrinks like `l_min` (membrane) and `l_min^3` (bending, once the sheet
//! leaves its plane); the stiffly stable alternative is [`super::rosenbrock`].

pub use super::control::StepInfo;
use super::control::{StepControl, Trial};
use super::Stepper;
use crate::model::system::{Rhs, SimError};
use crate::Vec3;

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

/// [`Rk4`] with its fixed step `dt`, as a [`Stepper`]: each step is `dt`, or the rest up to
/// `h_max` where that is within a relative `1e-6` of `dt` (stretched to land on it instead of
/// leaving a sliver). Its checks (an unstable step, node-speed growth) are the caller's, on
/// [`Stepper::fixed_start_velocity`].
pub struct FixedRk4 {
    pub rk: Rk4,
    pub dt: f64,
}

impl<R: Rhs + ?Sized> Stepper<R> for FixedRk4 {
    fn step(&mut self, rhs: &mut R, x: &mut [Vec3], h_max: f64) -> Result<StepInfo, SimError> {
        let h = if h_max <= self.dt * (1.0 + 1e-6) { h_max } else { self.dt };
        self.rk.step(rhs, x, h)?;
        Ok(StepInfo { h, rejected: 0 })
    }
    fn h(&self) -> f64 {
        self.dt
    }
    fn controller(&self) -> (f64, f64) {
        (self.dt, 0.0)
    }
    fn set_controller(&mut self, _h: f64, _err_prev: f64) {}
    fn end_derivatives(&self) -> (Option<&[Vec3]>, Option<&[Vec3]>) {
        (Some(self.rk.k1()), None)
    }
    fn fixed_start_velocity(&self) -> Option<&[Vec3]> {
        Some(self.rk.k1())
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

/// An embedded explicit Runge-Kutta stepper with a PI controller.
pub struct Erk {
    pub tab: &'static Tableau,
    pub rtol: f64,
    pub atol: f64,
    /// The step control: next trial step, PI memory, smallest step ([`super::control`]).
    pub ctl: StepControl,
    k: Vec<Vec<Vec3>>,
    tmp: Vec<Vec3>,
    fsal_valid: bool,
}

impl Erk {
    pub fn new(tab: &'static Tableau, n: usize, h: f64, rtol: f64, atol: f64) -> Erk {
        Erk {
            tab,
            rtol,
            atol,
            ctl: StepControl::new(h, tab.q, "error estimate too large"),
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

    /// Take one accepted step of at most `h_max` (retrying smaller ones as needed, see
    /// [`super::control`]); `x` is updated. A stage that meets an invalid state is retried with a
    /// quarter of the step (`x` is unchanged, so the stored first stage stays valid).
    pub fn step<R: Rhs + ?Sized>(&mut self, rhs: &mut R, x: &mut [Vec3], h_max: f64) -> Result<StepInfo, SimError> {
        let info = StepControl::step(
            self,
            |e| &mut e.ctl,
            h_max,
            |e, h| e.attempt(rhs, x, h).map(Trial::Error),
            |e| {
                if e.tab.fsal {
                    let last = e.k.len() - 1;
                    e.k.swap(0, last);
                    e.fsal_valid = true;
                } else {
                    e.fsal_valid = false;
                }
            },
        )?;
        x.copy_from_slice(&self.tmp);
        Ok(info)
    }
}

impl<R: Rhs + ?Sized> Stepper<R> for Erk {
    fn step(&mut self, rhs: &mut R, x: &mut [Vec3], h_max: f64) -> Result<StepInfo, SimError> {
        Erk::step(self, rhs, x, h_max)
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
        Erk::invalidate(self);
    }
    fn prime(&mut self, rhs: &mut R, x: &[Vec3]) -> Result<(), SimError> {
        Erk::prime(self, rhs, x)
    }
    fn translated(&mut self, dv: Vec3) {
        self.shift_first_stage(dv);
    }
    fn end_derivatives(&self) -> (Option<&[Vec3]>, Option<&[Vec3]>) {
        match Erk::end_derivatives(self) {
            Some((a, b)) => (Some(a), Some(b)),
            None => (None, None),
        }
    }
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

/// RK4's stability interval on the negative real axis: `|h lambda| <= 2.785` (the real root of
/// `|1 + z + z^2/2 + z^3/6 + z^4/24| = 1`, Hairer & Wanner II, IV.2, Fig. 2.1).
pub const RK4_REAL_STABILITY: f64 = 2.785;

/// An estimate of the stiffest relaxation rate of the sheet at `x`: the largest eigenvalue of
/// `(m0 / Ca) (-K)` with `K = dF/dx` the sparse membrane and bending stiffness (exact element
/// Hessians, `Membrane::stiffness_triplets`, `Bending::stiffness_triplets`) and `m0` the
/// self-mobility. The mesh-scale modes that limit an explicit step are the stiffest ones, and
/// on them the mobility acts mostly through its self term, so `m0` stands in for `M`.
/// Power iteration with a Rayleigh quotient from a fixed start (deterministic), 60 iterations:
/// it approaches the top eigenvalue from below. At the flat rest state `K` still holds the
/// bending stiffness of out-of-plane displacements, so the rate covers a sheet that leaves its
/// plane (membrane rates `~ l_min^-1`, bending `~ k_b l_min^-3`).
pub fn stiffest_rate(
    membrane: &crate::model::material::Membrane,
    bending: Option<&crate::model::bending::Bending>,
    x: &[Vec3],
    m0: f64,
    ca: f64,
) -> f64 {
    let n = 3 * x.len();
    let mut trip = membrane.stiffness_triplets(x);
    if let Some(b) = bending {
        trip.extend(b.stiffness_triplets(x));
    }
    // CSR of -K by sorting (row, col); duplicates summed in order
    trip.sort_by_key(|&(r, c, _)| (r, c));
    let mut rows = vec![0usize; n + 1];
    let mut cols: Vec<usize> = Vec::with_capacity(trip.len());
    let mut vals: Vec<f64> = Vec::with_capacity(trip.len());
    let mut last = (usize::MAX, usize::MAX);
    for (r, c, v) in trip {
        if (r, c) == last {
            *vals.last_mut().expect("an entry before") -= v;
        } else {
            cols.push(c);
            vals.push(-v);
            rows[r + 1] += 1;
            last = (r, c);
        }
    }
    for i in 0..n {
        rows[i + 1] += rows[i];
    }
    let mut v: Vec<f64> = (0..n).map(|i| (((i * 7919) % 1013) as f64 / 1013.0) - 0.5).collect();
    let mut w = vec![0.0; n];
    let mut lam = 0.0;
    for _ in 0..60 {
        let nv = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if nv == 0.0 {
            return 0.0;
        }
        v.iter_mut().for_each(|a| *a /= nv);
        for i in 0..n {
            let mut s = 0.0;
            for k in rows[i]..rows[i + 1] {
                s += vals[k] * v[cols[k]];
            }
            w[i] = s;
        }
        lam = v.iter().zip(&w).map(|(a, b)| a * b).sum::<f64>();
        std::mem::swap(&mut v, &mut w);
    }
    (m0 / ca * lam).max(0.0)
}
